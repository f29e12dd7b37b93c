"""The planners' rejection test of candidate sets (`rejected_sets`: the compiled
`cav.rejected_candidates`) against the constraint rows of each set tested one by one with the
simulator's `cav.rejects`, and the row test (`cav.cannot_meet`, through `rejects`) on cases worked by hand."""

from __future__ import annotations

import numpy as np
from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from coopcli.planning.constraints import rejected_sets
from coopcli.prediction.rollout import DT, KEEP_PREVIOUS_FOR, predict
from coopcli.scene.cav import CAVParams, rejects
from coopcli.scene.constraints import pair_rows
from coopcli.scene.index import build_scene_index
from coopcli.scene.perception import step_tables

from tests.prediction import scenes as S
from tests.prediction.random_scenes import random_sets, random_state

CP = CAVParams()
K = int(round(KEEP_PREVIOUS_FOR / DT))


def _rows_rejected(idx, st, sets, pred) -> np.ndarray:
    """(B,) bool: some row of candidate b fails `rejects` (the rows listed by `pair_rows`)."""
    b_n, n = sets.shape[:2]
    s, v = pred.s[:, :, K], pred.v[:, :, K]
    hl = 0.5 * st.length
    bb, ii, jj, kk, z = pair_rows(idx, st, sets)
    ri, rj = st.route[ii], st.route[jj]
    inf = np.full(len(bb), np.inf)
    bad = rejects(CP, K * DT, (s + hl).ravel(), (s - hl).ravel(), v.ravel(),
                  np.tile(step_tables(idx).v_cap[st.route], b_n), np.concatenate([bb * n + ii, bb * n + jj]),
                  np.concatenate([idx.rp_target_a[ri, rj, kk], idx.rp_stop_b[ri, rj, kk]]),
                  np.concatenate([-inf, pred.t_min[bb, jj, z]]), np.concatenate([pred.zone_exit_t[bb, ii, z], inf]),
                  np.tile(hl, b_n))
    out = np.zeros(b_n, dtype=bool)
    np.logical_or.at(out, np.concatenate([bb, bb]), bad)
    return out


# (map, seed, vehicles, sets): random scenes, and one where a CAV is past halting for its new
# partner after the latency (tests/prediction/test_properties.py's example): rejected
CASES = [(name, seed, 8, 6) for name in ("crossing", "roundabout", "t-junction", "main-road") for seed in range(6)]
CASES.append(("crossing", 21788349, 8, 4))


def test_rejected_sets_equal_the_rows_tested_one_by_one():
    driver = Driver(IDM(), RuleGapAcceptance())
    maps = {"crossing": S.crossing(), "roundabout": S.roundabout(), "t-junction": S.shipped("t-junction"),
            "main-road": S.shipped("main-road")}
    index = {k: build_scene_index(m) for k, m in maps.items()}
    n_sets = n_rejected = 0
    for name, seed, n, b in CASES:
        m, idx = maps[name], index[name]
        rng = np.random.default_rng(seed)
        st = random_state(m, idx, rng, n)
        sets = random_sets(idx, st, rng, b)
        pred = predict(idx, st, sets, driver, horizon=10.0)
        got = rejected_sets(idx, st, sets, pred, CP, K, DT, None)
        assert np.array_equal(got, _rows_rejected(idx, st, sets, pred)), (name, seed)
        n_sets += len(got)
        n_rejected += int(got.sum())
    assert 0 < n_rejected < n_sets


def _one_row(front: float, rear: float, v: float, s_line: float, t_min: float, t_max: float) -> bool:
    """`rejects` of one row at t = 0 (v_cap 15 m/s)."""
    one = np.zeros(1, dtype=np.intp)
    return bool(rejects(CP, 0.0, np.array([front]), np.array([rear]), np.array([v]), np.array([15.0]), one,
                        np.array([s_line]), np.array([t_min]), np.array([t_max]), np.array([0.5 * (front - rear)]))[0])


def test_cannot_meet_by_hand():
    """A t_min row: past the line before t_min, or unable to stop before it at b_reject (4 m/s^2)
    and crossing it before t_min; a t_max row: the rear cannot pass the target line in time."""
    # t_min rows (t_max = inf): 10 m/s needs 12.5 m to stop at 4 m/s^2
    assert _one_row(front=21.0, rear=17.0, v=0.0, s_line=20.0, t_min=5.0, t_max=np.inf)  # past the line
    assert _one_row(front=10.0, rear=6.0, v=10.0, s_line=20.0, t_min=5.0, t_max=np.inf)
    assert not _one_row(front=0.0, rear=-4.0, v=10.0, s_line=20.0, t_min=5.0, t_max=np.inf)
    assert not _one_row(front=10.0, rear=6.0, v=10.0, s_line=20.0, t_min=-1.0, t_max=np.inf)  # t_min is past
    # t_max rows (t_min = -inf): 30 m from standstill at 2 m/s^2 takes sqrt(30) = 5.5 s
    assert _one_row(front=4.0, rear=0.0, v=0.0, s_line=30.0, t_min=-np.inf, t_max=4.0)
    assert not _one_row(front=4.0, rear=0.0, v=0.0, s_line=30.0, t_min=-np.inf, t_max=5.2)  # slack 0.5 s
    assert not _one_row(front=34.0, rear=30.5, v=0.0, s_line=30.0, t_min=-np.inf, t_max=0.0)  # passed


def test_the_one_call_is_the_reference_with_a_previous_set():
    """`rejected_sets` (one compiled call) equals `rejected_sets_numpy` (the cav functions on numpy
    arrays), with no previous set and with previous sets the candidates keep or drop pairs of."""
    from coopcli.planning.constraints import rejected_sets_numpy

    driver = Driver(IDM(), RuleGapAcceptance())
    maps = {"crossing": S.crossing(), "roundabout": S.roundabout(), "t-junction": S.shipped("t-junction")}
    index = {k: build_scene_index(m) for k, m in maps.items()}
    n_rejected = 0
    for name, seed, n, b in CASES[:18] + CASES[-1:]:
        m, idx = maps[name], index[name]
        rng = np.random.default_rng(seed)
        st = random_state(m, idx, rng, n)
        sets = random_sets(idx, st, rng, b)
        pred = predict(idx, st, sets, driver, horizon=10.0)
        for previous in (None, sets[0], sets[-1] | sets[0], rng.uniform(size=(st.n, st.n)) < 0.4):
            got = rejected_sets(idx, st, sets, pred, CP, K, DT, previous)
            want = rejected_sets_numpy(idx, st, sets, pred, CP, K, DT, previous)
            assert got.dtype == want.dtype and np.array_equal(got, want), (name, seed)
            n_rejected += int(got.sum())
    assert n_rejected > 0
