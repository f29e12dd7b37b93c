"""The compiled parts of scoring a rollout (`rollout.scored`) are their references, bit for bit: the
collision check in one pass (`rectangles.rollout_overlaps` vs the grid poses, block prefilter and
hits of `rollout._overlaps_numpy`) and the crossings of rising rollouts (bisection vs the scan)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from coopcli.prediction.crossings import first_crossing, first_crossings
from coopcli.prediction.rollout import _overlaps, _overlaps_numpy
from coopcli.scene.index import build_scene_index

from tests.prediction import scenes as S
from tests.prediction.random_scenes import random_state

MAPS = ("t-junction", "roundabout-4", "right-before-left")


def _rollouts(rng: np.random.Generator, s0: np.ndarray, b_n: int, n_t1: int, dtype) -> np.ndarray:
    """(T+1, N, B) arc lengths [m] rising from s0 (N,), every candidate at its own speeds, in the
    layout the step engine returns (a transposed (B, N, T+1) array)."""
    v = rng.uniform(0.0, 15.0, (b_n, len(s0), n_t1 - 1)) * (rng.uniform(size=(b_n, len(s0), 1)) < 0.8)
    s = s0[None, :, None] + np.concatenate([np.zeros((b_n, len(s0), 1)), np.cumsum(0.1 * v, axis=-1)], axis=-1)
    return s.astype(dtype).transpose(2, 1, 0)


@pytest.mark.parametrize("name", MAPS)
def test_the_one_pass_collision_check_is_the_reference(name):
    """Dense random scenes (hits at many samples), one to twenty candidates, float64 and float32,
    both layouts, vehicles left out (invalid), past their leave line (exit margins 0, 5 and 20 m),
    and samples before the grid's start (a cell below 0, read from the end of the flat grid) or NaN."""
    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(11)
    n_hits = 0
    for case in range(24):
        st = random_state(m, idx, rng, int(rng.integers(2, 13)))
        b_n = int(rng.choice([1, 2, 3, 5, 8, 20]))
        s = _rollouts(rng, st.s, b_n, int(rng.choice([2, 13, 61, 121])), np.float32 if case % 3 == 0 else np.float64)
        if case % 4 == 1:
            st = replace(st, valid=np.arange(st.n) % 3 != 1)
        if case % 5 == 2:
            s = s.copy()
            s[: 3, 0] = -2.0 - 5.0 * rng.uniform(size=(min(3, len(s)), b_n))
        if case % 7 == 3:
            s = s.copy()
            s[-1, -1, 0] = np.nan
        if case % 2:
            s = np.ascontiguousarray(s)
        margin = float(rng.choice([0.0, 5.0, 20.0]))  # the world's exit margin: where vehicles leave
        got, want = _overlaps(idx, st, st.route, s, margin), _overlaps_numpy(idx, st, st.route, s, margin)
        assert got.dtype == want.dtype and got.shape == want.shape and np.array_equal(got, want)
        n_hits += int(want.sum())
    assert n_hits > 20


def test_the_cos_sin_table_is_numpys_for_any_gather():
    idx = build_scene_index(S.shipped("roundabout-4"))
    h = idx.collision_grid()[2].ravel()
    c, s = (a.ravel() for a in idx.collision_trig())
    rng = np.random.default_rng(2)
    for n in (1, 3, 8, 17, 64, 1000):
        f = rng.integers(0, len(h), n)
        assert np.array_equal(np.cos(h[f]).view(np.uint32), c[f].view(np.uint32))
        assert np.array_equal(np.sin(h[f]).view(np.uint32), s[f].view(np.uint32))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_crossings_of_rising_rollouts_are_the_scan(dtype):
    """Rollouts rising (with standstills), one falling back a step and one with a NaN: every count and
    time is `first_crossing`'s scan, lines before, on, between and past the samples."""
    rng = np.random.default_rng(5)
    b_n, n, n_t1 = 4, 6, 31
    x = np.cumsum(rng.uniform(0, 2, (b_n, n, n_t1)) * (rng.uniform(size=(b_n, n, n_t1)) < 0.7), axis=-1).astype(dtype)
    x[0, 1, 10] -= dtype(1.0)
    x[1, 2, 5] = np.nan
    line = np.concatenate([x[0, :, [0, 7, 7, 30]].T + dtype(0.0), np.full((n, 1), 1e3, dtype=dtype),
                           np.full((n, 1), -5.0, dtype=dtype), rng.uniform(0, 40, (n, 3)).astype(dtype)], axis=1)
    shift = rng.uniform(-3, 3, n).astype(dtype)
    t = np.arange(n_t1) * 0.1
    e, tt, hit = first_crossings(line, x, shift, t)
    for b in range(b_n):
        for i in range(n):
            for k in range(line.shape[1]):
                c, tk = first_crossing(x, b, i, shift[i], line[i, k], t, 0.1)
                assert e[b, i, k] == c and hit[b, i, k] == (c < n_t1)
                assert tt[b, i, k] == tk or (np.isnan(tt[b, i, k]) and np.isnan(tk))
    assert hit.any() and not hit.all() and (e == 0).any()


@pytest.mark.parametrize("name", ["t-junction", "roundabout-4"])
def test_the_scores_in_one_call_are_zone_events_and_the_loss_integrals(name):
    """`scores.rollout_scores` returns `zone_events`' results and the loss integrals of
    `cost.loss_integrals_numpy` (an invalid vehicle among them), bit for bit; a Prediction's time loss
    and switching cost are `cost`'s of its records (with and without a previous order)."""
    from coopcli.prediction.cost import loss_integrals_numpy, switching_cost, time_loss, weights
    from coopcli.prediction.crossings import zone_events
    from coopcli.prediction.rollout import _zone_lines, predict
    from coopcli.prediction.scores import rollout_scores
    from coopcli.scene.interactions import pair_zones

    from tests.prediction.random_scenes import random_sets
    from tests.prediction.test_numba_engine import DRIVERS

    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(3)
    switched = 0
    for case in range(6):
        st = random_state(m, idx, rng, int(rng.integers(2, 11)))
        st = replace(st, t_slow=rng.uniform(0.0, 30.0, st.n) * (rng.uniform(size=st.n) < 0.5))
        sets = random_sets(idx, st, rng, 5)
        valid = st.valid.copy()
        valid[-1] = case % 2 == 0
        prev = rng.uniform(size=(st.n, st.n)) < 0.3
        for previous in (prev, None):
            pred = predict(idx, replace(st, valid=valid), sets, DRIVERS["idm"], previous_order=previous)
            assert np.array_equal(pred.weights, weights(st.t_slow))
            assert np.array_equal(pred.time_loss, time_loss(pred.v, pred.v_max, pred.weights, 0.2, valid))
            assert np.array_equal(pred.switching_cost, switching_cost(pred.order, previous))
            assert np.array_equal(pred.cost, pred.time_loss + pred.switching_cost)
        x = pred.s
        stop, target = _zone_lines(idx, x.dtype)
        overlap = rng.uniform(size=(len(sets), st.n, st.n)) < 0.02
        zargs = (stop, target, x, (0.5 * st.length).astype(x.dtype), pred.t, idx.rz_zone, idx.rz_valid, pred.route,
                 valid, *pair_zones(idx, st, pred.route), sets, overlap, idx.n_zones)
        got = rollout_scores(*zargs, pred.v, pred.v_max, 0.2)
        want = zone_events(*zargs)
        assert len(got) == len(want) + 1
        for g, w in zip(got[:11], want):
            assert g.dtype == w.dtype and g.shape == w.shape and np.array_equal(g, w)
        assert np.array_equal(got[11], loss_integrals_numpy(pred.v, pred.v_max, 0.2))
        switched += int(switching_cost(want[7], prev).sum())
    assert switched > 0
