"""The motion model every reader fills (mocap.Capture), its forward kinematics, joint maps, glitches."""
