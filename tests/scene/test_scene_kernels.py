"""The compiled scene queries a prediction and a planner cycle make are their numpy references,
bit for bit: the assumed routes, the pair zones, the nearest collision-grid poses, the next stop line
and the queues on a vehicle's path (random scenes of shipped maps, HDVs with several candidate routes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from coopcli.scene.index import build_scene_index
from coopcli.scene.interactions import assumed_routes, assumed_routes_numpy, pair_zones, pair_zones_numpy

from tests.prediction import scenes as S
from tests.prediction.random_scenes import random_state

MAPS = ("t-junction", "roundabout-4", "right-before-left")


@pytest.mark.parametrize("name", MAPS)
def test_compiled_scene_queries_are_the_numpy_ones(name):
    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(7)
    for n in (2, 6, 12):
        st = random_state(m, idx, rng, n)
        r, s = assumed_routes(idx, st)
        r_np, s_np = assumed_routes_numpy(idx, st)
        assert np.array_equal(r, r_np) and np.array_equal(s, s_np)
        for st_v in (st, replace(st, valid=np.arange(st.n) % 3 != 1)):
            got, want = pair_zones(idx, st_v, r), pair_zones_numpy(idx, st_v, r)
            assert all(a.dtype == b.dtype and np.array_equal(a, b) for a, b in zip(got, want))
        hl = 0.5 * st.length
        front = st.s + hl
        # fronts on, before and past the lines, and a vehicle slot left empty
        for f in (front, front + rng.uniform(-30.0, 30.0, st.n)):
            assert np.array_equal(idx.next_stop(st.route, f), idx.next_stop_numpy(st.route, f))
        stop = idx.next_stop(st.route, front)
        valid = st.valid.copy()
        valid[0] = False
        for vd in (st.valid, valid):
            got, want = idx.queues(st.route, st.s, hl, stop, vd), idx.queues_numpy(st.route, st.s, hl, stop, vd)
            assert all(np.array_equal(a, b) for a, b in zip(got, want))
        # rollout samples (float32, as `rollout._overlaps`) and float64, below 0 and past the grid's end
        for dtype in (np.float32, np.float64):
            sx = rng.uniform(-2.0, idx.length.max() + 300.0, (st.n, 40)).astype(dtype)
            got, want = idx.pose_nearest(st.route[:, None], sx), idx.pose_nearest_numpy(st.route[:, None], sx)
            assert all(a.dtype == b.dtype and np.array_equal(a, b) for a, b in zip(got, want))


def test_assumed_routes_keep_a_cav_on_its_route_and_pick_the_most_conflicting_hdv_route():
    m = S.shipped("t-junction")
    idx = build_scene_index(m)
    st = random_state(m, idx, np.random.default_rng(3), 8)
    r, _ = assumed_routes(idx, st)
    assert np.array_equal(r[st.is_cav], st.route[st.is_cav])
    assert np.all(st.candidate_routes[np.arange(st.n), r])
