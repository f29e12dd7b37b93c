"""The CAVs' geometric shield in SUMO (no SUMO needed): a CAV can always stop before a footprint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def index():
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.simulate import scene_index

    return scene_index(load_scenario(ROOT / "maps/main-road.json"))


def _scene(index, s_other: float, r_other: int):
    """A CAV on route 0 at s = 60 m, 8 m/s, and a standing HDV at (r_other, s_other)."""
    route = np.array([0, r_other])
    s = np.array([60.0, s_other])
    x, y, h = index.pose_xyh(route, s)
    return dict(route=route, s=s, v=np.array([8.0, 0.0]), x=x, y=y, h=h, length=np.full(2, 4.5),
                width=np.full(2, 1.8), valid=np.ones(2, bool), cav=np.array([True, False]))


def test_cav_is_capped_to_stop_before_a_standing_vehicle_on_its_path(index):
    from coopcli.simulation.sumo.shield import MARGIN, PAD, shield_speed

    sc = _scene(index, 72.0, 0)  # 12 m ahead on its own lane
    cap = shield_speed(index, **sc, b_max=7.0, emergency=9.0, dt=0.1)
    assert np.isinf(cap[1])  # HDVs are SUMO's
    free = 12.0 - 4.5 - PAD  # [m] the CAV's centre may advance until its padded rectangle touches the HDV's
    assert np.isfinite(cap[0]) and cap[0] <= np.sqrt(2 * 7.0 * (free - MARGIN)) + 1e-9
    # 8 m ahead it cannot stop in time any more: it brakes at the emergency deceleration, not harder
    sc = _scene(index, 68.0, 0)
    assert shield_speed(index, **sc, b_max=7.0, emergency=9.0, dt=0.1)[0] == pytest.approx(8.0 - 9.0 * 0.1)


def test_cav_is_free_when_nothing_stands_in_its_way(index):
    from coopcli.simulation.sumo.shield import shield_speed

    sc = _scene(index, 40.0, 0)  # behind it
    assert np.isinf(shield_speed(index, **sc, b_max=7.0, emergency=9.0, dt=0.1)[0])


def test_overlap_is_the_rectangle_test():
    from coopcli.simulation.sumo.shield import overlap

    one = np.ones(1)
    a = (np.zeros(1), np.zeros(1), np.zeros(1), 4.5 * one, 1.8 * one)
    # side by side 1.9 m apart: free; 1.7 m: overlapping; rotated 90 degrees 3.0 m ahead: overlapping
    assert not overlap(*a, np.zeros(1), 1.9 * one, np.zeros(1), 4.5 * one, 1.8 * one)[0, 0]
    assert overlap(*a, np.zeros(1), 1.7 * one, np.zeros(1), 4.5 * one, 1.8 * one)[0, 0]
    assert overlap(*a, 3.0 * one, np.zeros(1), np.pi / 2 * one, 4.5 * one, 1.8 * one)[0, 0]
    assert not overlap(*a, 3.5 * one, np.zeros(1), np.pi / 2 * one, 4.5 * one, 1.8 * one)[0, 0]


def test_compiled_first_hit_is_the_rectangle_test():
    """_first_blocked (numba) finds the first sample the broadcast `overlap` finds, on random scenes."""
    from coopcli.simulation.sumo.shield import _first_blocked, overlap

    rng = np.random.default_rng(0)
    for _ in range(20):
        e, k, c = 3, 12, 5
        px, py = rng.uniform(-10, 10, (e, k)), rng.uniform(-10, 10, (e, k))
        ph = rng.uniform(-np.pi, np.pi, (e, k))
        el, ew = np.full(e, 5.5), np.full(e, 2.8)
        xc, yc, hc = rng.uniform(-10, 10, c), rng.uniform(-10, 10, c), rng.uniform(-np.pi, np.pi, c)
        lc, wc = np.full(c, 4.5), np.full(c, 1.8)
        other = rng.random((e, c)) < 0.7
        n_look = rng.integers(0, k + 1, e)
        hit = overlap(px.ravel(), py.ravel(), ph.ravel(), np.repeat(el, k), np.repeat(ew, k), xc, yc, hc, lc,
                      wc).reshape(e, k, c) & other[:, None, :] & (np.arange(k)[None, :, None] < n_look[:, None, None])
        want = np.where(hit.any(axis=(1, 2)), np.argmax(hit.any(axis=2), axis=1), -1)
        got = _first_blocked(px, py, ph, el, ew, xc, yc, hc, lc, wc, other, n_look)
        assert np.array_equal(got, want)
