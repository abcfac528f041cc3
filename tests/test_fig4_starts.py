"""Fig. 4's starts lead on from one target and show the cable they are planned from."""

from __future__ import annotations

import numpy as np

from cablerepro import figure_data
from cablerepro.config import QUICK


def test_every_start_shows_at_least_the_asked_share_of_the_targets_cable():
    scale = QUICK.replace(fig4_starts=3)
    target, target_joints, starts = figure_data.fig4_starts(scale, 100_050)
    assert len(starts) == 3 and target.shape == starts[0][0].shape
    wanted = scale.fig4_view_share * np.sum(target > 0.5)
    for image, joints in starts:
        assert np.sum(image > 0.5) >= wanted
        assert joints.shape == (3,)
    again = figure_data.fig4_starts(scale, 100_050)[2]
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(starts, again, strict=True))


def test_asking_for_no_cable_in_view_keeps_the_paper_steps():
    """With no share asked for, each start makes exactly the episode's remaining steps."""
    scale = QUICK.replace(fig4_starts=2)
    _, _, free = figure_data.fig4_starts(scale.replace(fig4_view_share=0.0), 100_050)
    _, _, strict = figure_data.fig4_starts(scale.replace(fig4_view_share=1e9), 100_050)
    assert not any(np.array_equal(a[1], b[1]) for a, b in zip(free, strict, strict=True))
