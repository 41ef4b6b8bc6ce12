"""Drawing: per-frame scene data (no GL), GL drawables, the window, offscreen rendering, the notebook player."""
