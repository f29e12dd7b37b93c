"""Where a predicted vehicle leaves the scene: the roll and the collision check use one leave line,
the world's (`WorldModel.exit_margin` past the exit border, `scene.world.leave_lines`), as the
simulator removes a vehicle there (SimConfig.exit_margin)."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.prediction.rollout import _overlaps, _overlaps_numpy
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state
from coopcli.scene.world import EXIT_MARGIN, WorldModel, leave_lines

from tests.prediction import scenes as S

ROUTE = "E1-X2"  # t-junction: exit border at 136 m, route end at 200 m, last zone left at 113 m


@pytest.mark.parametrize("cav", [False, True])
@pytest.mark.parametrize("margin", [0.0, 5.0, EXIT_MARGIN])
def test_a_vehicle_that_has_left_is_in_nobodys_way(margin, cav):
    """A slow vehicle just before the exit border and a fast one behind it: once the slow one has
    left (world.exit_margin past the border) the fast one no longer sees it and may drive on through
    where it would be; that is no collision (a collision check at the default 20 m margin saw one
    in each case at margin 0 and for the HDVs' second case at 5 m)."""
    m = S.shipped("t-junction")
    world = WorldModel(exit_margin=margin)
    for s_slow, v_slow, s_fast, v_fast in [(135.0, 0.5, 120.0, 10.0), (135.5, 0.0, 115.0, 13.0)]:
        p, idx, st = S.run(m, [(ROUTE, s_slow, v_slow), (ROUTE, s_fast, v_fast)], world=world,
                           is_cav=np.array([cav, cav]))
        leave = leave_lines(idx, margin)[st.route]
        assert np.all(p.s[0, :, -1] > leave)  # both left within the horizon
        assert not p.collision[0] and not p.overlap.any()


def test_the_collision_check_stops_seeing_a_vehicle_at_the_worlds_leave_line():
    """Two vehicles on one route at the same arc length overlap before the leave line and not past
    it, whatever the margin; the compiled check is its reference at each margin."""
    m = S.shipped("t-junction")
    idx = build_scene_index(m)
    r = m.route_index()[ROUTE]
    st = make_state([r, r], [100.0, 100.0], [0.0, 0.0], len(m.routes))
    for margin in (0.0, 5.0, EXIT_MARGIN, 40.0):
        line = float(leave_lines(idx, margin)[r])
        # (T+1, N, B): both at line - 1 m, then both at line + 1 m (one candidate)
        both = np.array([line - 1.0, line + 1.0])[:, None, None].repeat(2, axis=1)
        for s in (both, both[1:]):
            got = _overlaps(idx, st, st.route, s, margin)
            assert np.array_equal(got, _overlaps_numpy(idx, st, st.route, s, margin))
            assert got[0, 0, 1] == (len(s) == 2)


def test_joined_predictions_leave_at_the_worlds_line_too():
    """`predict_joined` scores each call with its world: at exit_margin 0 the scenes above, rolled
    together, are the predictions alone (no collision)."""
    from coopcli.prediction.joined import PredictCall, predict_joined
    from coopcli.prediction.priority_sets import from_pairs
    from coopcli.prediction.rollout import predict
    from tests.prediction.test_joined import IDM_RULE, assert_same

    m = S.shipped("t-junction")
    idx = build_scene_index(m)
    r = m.route_index()[ROUTE]
    world = WorldModel(exit_margin=0.0)
    calls = [PredictCall(make_state([r, r], [s_slow, s_fast], [v_slow, v_fast], len(m.routes)), from_pairs([[]], 2))
             for s_slow, v_slow, s_fast, v_fast in [(135.0, 0.5, 120.0, 10.0), (135.5, 0.0, 115.0, 13.0)]]
    for c, p in zip(calls, predict_joined(idx, calls, IDM_RULE, world=world)):
        assert_same(predict(idx, c.state, c.sets, IDM_RULE, world=world), p)
        assert not p.collision.any()
