"""The human drivers' gap judgement: distance weight and impatience (coopcli/simulation/hdv.py)."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.simulation.hdv import HDVParams, critical_gap_now, judged_speed

LIMIT = 50 / 3.6  # [m/s]


def test_time_based_rule_by_default():
    v = np.array([0.0, 0.05, 3.0, 13.9, 20.0])
    p = HDVParams()
    assert np.array_equal(judged_speed(v, p), np.maximum(v, p.v_floor_major))
    t_c, t_f = np.array([5.0, 6.0]), np.array([3.0, 3.6])
    assert np.array_equal(critical_gap_now(t_c, t_f, np.array([0.0, 100.0]), p), t_c)


def test_slow_vehicles_judged_to_arrive_sooner_fast_ones_later():
    p = HDVParams(gap_distance_weight=0.5)
    v = np.array([4.0, LIMIT, 20.0])
    judged = judged_speed(v, p)
    assert judged[0] > v[0]  # 4 m/s judged faster, the driver is more careful
    assert judged[1] == pytest.approx(LIMIT)  # at v_ref = 50 km/h time and distance agree
    assert judged[2] < v[2]  # a speeder is judged slower: a shorter time gap is accepted
    assert judged[0] == pytest.approx(np.sqrt(4.0 * LIMIT))
    # w = 1: pure distance (every vehicle judged at the reference speed)
    assert np.allclose(judged_speed(v, HDVParams(gap_distance_weight=1.0)), LIMIT)


def test_impatience_shrinks_the_critical_gap_down_to_the_follow_up_time():
    p = HDVParams(impatience=0.05)
    t_c, t_f = np.full(4, 5.0), np.full(4, 3.0)
    now = critical_gap_now(t_c, t_f, np.array([0.0, 10.0, 40.0, 400.0]), p)
    assert np.allclose(now, [5.0, 4.5, 3.0, 3.0])


@pytest.mark.parametrize("bad", [dict(gap_distance_weight=-0.1), dict(gap_distance_weight=1.5), dict(impatience=-1.0)])
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValueError):
        HDVParams(**bad)


def test_impatient_distance_judging_drivers_run_the_same_in_numba_and_numpy():
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import simulate_run
    from tests.conftest import REPO
    from tests.simulation.test_simulation import _same_run

    m = load_scenario(REPO / "maps" / "main-road.json")
    cfg = SimConfig(duration=20.0, hdv=HDVParams(gap_distance_weight=0.5, impatience=0.05))
    a = simulate_run(m, "none", 0.0, 3, cfg)
    assert _same_run(a, simulate_run(m, "none", 0.0, 3, cfg, reference=True))
    # and they drive differently from the default drivers (the options are not ignored)
    b = simulate_run(m, "none", 0.0, 3, SimConfig(duration=20.0))
    assert not np.array_equal(a.s, b.s, equal_nan=True)
