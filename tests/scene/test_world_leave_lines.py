"""`scene.world.leave_lines`: each route's leave line, one table per exit margin."""

from __future__ import annotations

import numpy as np

from coopcli.scene.index import build_scene_index
from coopcli.scene.world import leave_at, leave_lines

from tests.prediction import scenes as S


def test_leave_lines_are_leave_at_of_each_route_per_margin():
    """The margin past the exit border, at most to 0.5 m before the route's end, never before the
    border; one read-only table per margin, kept on the index."""
    idx = build_scene_index(S.shipped("t-junction"))
    for margin in (0.0, 5.0, 20.0, 70.0):
        lines = leave_lines(idx, margin)
        assert lines.shape == (idx.n_routes,) and not lines.flags.writeable
        assert np.array_equal(lines, leave_at(idx.s_exit, idx.length, margin))
        assert np.all(lines >= idx.s_exit) and np.all(lines <= np.maximum(idx.length - 0.5, idx.s_exit))
        assert leave_lines(idx, margin) is lines
    assert np.array_equal(leave_lines(idx, 5.0), idx.s_exit + 5.0)
    assert np.array_equal(leave_lines(idx, 70.0), idx.length - 0.5)
