"""Rotations and kinematic trees: the math every layer shares."""
