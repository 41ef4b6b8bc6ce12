"""The viewer's foot contacts under Xvfb: key C marks each foot in contact, the HUD states the
trial's figures. (Its own module, after tests/test_foundation.py: opening a window imports
PyOpenGL for the rest of the session.)"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.display


def test_viewer_marks_contacts_under_the_feet_and_states_the_figures(xvfb, tmp_path):
    import imageio.v3 as iio

    from smplmocap.pipeline import load_trial
    from smplmocap.retargeting.feet import trial_feet
    from smplmocap.view.gl.drawables import CONTACT_COLORS
    from smplmocap.view.scene import FLOOR_COLOR
    from smplmocap.viewer import Viewer

    trial = load_trial()
    feet = trial_feet(trial)
    both = int(np.flatnonzero(feet.contacts.contact.all(axis=1))[0])
    right_only = int(np.flatnonzero(~feet.contacts.contact[:, 0] & feet.contacts.contact[:, 1])[10])
    v = Viewer(trial, size=(640, 480))
    pg = v.pygame

    def key(k, u):
        pg.event.post(pg.event.Event(pg.KEYDOWN, key=k, mod=0, unicode=u, scancode=0))
        v.tick(0.0)

    def shot(name):
        return iio.imread(v.screenshot(tmp_path / name, hud=False))[..., :3].astype(float)

    def marks(img):
        # a mark's pixels: its colour blended (alpha 0.75) over the floor's
        return [np.all(np.abs(img - (0.75 * np.array(c) + 0.25 * np.array(FLOOR_COLOR)) * 255) < 45, axis=-1).sum()
                for c in CONTACT_COLORS]  # fmt: skip

    try:
        key(pg.K_SPACE, " ")
        key(pg.K_f, "f")
        v.seek(both)
        v.tick(0.0)
        off = marks(shot("off.png"))
        key(pg.K_c, "c")
        assert v.state.show_contacts
        on = marks(shot("on.png"))
        assert off[0] < 20 and off[1] < 20
        assert on[0] > 300 and on[1] > 300  # both feet down: both marks
        v.seek(right_only)
        v.tick(0.0)
        one = marks(shot("one.png"))
        assert one[0] < 20 and one[1] > 300
        line = v.hud_lines()[2]
        b = feet.body
        assert f"sink {b.penetration_mean:.0f}/{b.penetration_p95:.0f} mm" in line
        assert f"skate {b.skate_mean:.1f} mm/frame" in line
    finally:
        v.close()
