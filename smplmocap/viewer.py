"""The interactive window: ``python -m smplmocap.viewer [ASF [AMC [MODEL]]]`` (or ``smplmocap view``).

With no arguments it plays the bundled CMU trial 07_05 on the bundled stand-in body; one
``.bvh`` or ``.npz`` (SMPL, SMPL+H, SMPL-X motion) plays that file. The window
(:class:`Viewer`, from :mod:`smplmocap.view.window`) opens it, feeds its events to
:class:`~smplmocap.view.controls.Controls`, draws each frame with
:class:`~smplmocap.view.gl.renderer.SceneRenderer` and the :class:`~smplmocap.view.gl.hud.Hud`, and keeps
the timing (play at the capture rate in real time, skipping frames when drawing is slower;
speed x0.125 to x8; loop). The command line is :mod:`smplmocap.commands.view`.

Keys: Space play/pause; ``.``/Right next frame, ``,``/Left previous (Shift: 10 frames);
Home/End; ``[``/``]`` slower/faster; L loop; K ASF skeleton; J SMPL joints; M body mesh;
C foot contacts (marks under the feet; the HUD states the trial's sink/float/skate); F follow camera; R reset camera; P screenshot; H or ? help; Esc/Q quit.
Mouse: left drag orbits, right drag or Shift+left drag pans, wheel zooms, the bottom slider scrubs.

Tests drive it through :class:`Viewer`: ``handle_event``, ``step(dt)``, ``tick()``, ``state``,
``screenshot(path)``, ``reset()`` and ``run(max_frames)``. This module is the entry point of
``python -m smplmocap.viewer`` (``smplmocap view`` with the same arguments) and re-exports the
window's names; it imports the command line, and the command line never imports it.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from .cli import main as _cli_main
from .view.window import SPEEDS, Playback, Viewer, ViewerState, require_pygame

__all__ = ["SPEEDS", "Playback", "Viewer", "ViewerState", "main", "require_pygame"]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m smplmocap.viewer [ASF [AMC [MODEL]]]``: ``smplmocap view`` with the same
    arguments, through the command line's one error path; returns the exit code."""
    return _cli_main(["view", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
