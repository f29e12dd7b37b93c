"""The bookkeeping between the fixed point's passes (`prediction.passes`): `settle` against its
numpy reference; `begin_pass` leaves the worlds and the watch as a new pass finds them."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.prediction.early_stop import early_stop
from coopcli.prediction.passes import begin_pass, first_rows, first_rows_numpy, settle, settle_numpy
from coopcli.prediction.restart import marks
from coopcli.scene.step import Maneuver, TMinWatch, new_world

pytest.importorskip("numba")


def _case(seed: int):
    """B worlds of N vehicles whose positions rise over T+1 samples, lines (some off the route, some
    crossed at t = 0 or never), pair rows by world, and a watch with bounds around some exits."""
    rng = np.random.default_rng(seed)
    b_n, n, n_z, n_t = 5, 6, 3, 20
    t = np.arange(n_t + 1) * 0.2
    s_b = np.cumsum(rng.uniform(0.0, 2.0, (b_n, n, n_t + 1)) * (rng.uniform(size=(b_n, n, 1)) < 0.8), axis=2)
    s_b[0, 0, 3:] = s_b[0, 0, 3]  # a vehicle that stopped
    line = np.where(rng.uniform(size=(n, n_z)) < 0.2, np.inf, rng.uniform(-1.0, 30.0, (n, n_z)))
    shift = -rng.uniform(2.0, 3.0, n)
    n_rows = 25
    bb = np.sort(rng.integers(0, b_n, n_rows))
    bb[bb == 3] = 2  # a world without rows
    ii, jj, zz = rng.integers(0, n, n_rows), rng.integers(0, n, n_rows), rng.integers(0, n_z, n_rows)
    row_off = np.searchsorted(bb, np.arange(b_n + 1)).astype(np.intp)
    watched = np.zeros((b_n, n, n_z), dtype=bool)
    watched[bb, jj, zz] = True
    lo = np.where(rng.uniform(size=watched.shape) < 0.5, -np.inf, rng.uniform(0.0, 2.0, watched.shape))
    hi = np.where(rng.uniform(size=watched.shape) < 0.3, np.inf, rng.uniform(2.0, 4.0, watched.shape))
    watch = TMinWatch(on=True, watched=watched, lo=lo, hi=hi, entry=np.full(watched.shape, -1, dtype=np.intp),
                      thr=np.zeros((1, n_t)), halt=np.zeros((1, n_t), dtype=bool))
    t_in = np.where(rng.uniform(size=(b_n, n, n_z)) < 0.5, -np.inf, rng.uniform(0.0, 4.0, (b_n, n, n_z)))
    held = rng.uniform(size=b_n) < 0.4
    return s_b, line, shift, t, row_off, ii, jj, zz, watch, held, t_in


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("check", [True, False])
def test_settle_matches_its_reference(seed, check):
    """t_next, the t_min used and the next pass's candidates, compiled and in numpy, for all worlds
    and for a subset (the others' entries untouched), with the watch on and off."""
    s_b, line, shift, t, row_off, ii, jj, zz, watch, held, t_in = _case(seed)
    b_n = s_b.shape[0]
    for sel in (np.arange(b_n), np.array([0, 2, 3])):
        for w in (watch, watch._replace(on=False)):
            out = []
            for f in (settle, settle_numpy):
                t_next, t_used = t_in.copy(), np.full_like(t_in, 7.0)
                nxt = f(s_b, sel, line, shift, t, row_off, ii, jj, zz, w, check, held, t_next, t_used)
                out.append((nxt, t_next, t_used))
            (a, ta, ua), (b, tb, ub) = out
            assert np.array_equal(a, b) and np.array_equal(ta, tb) and np.array_equal(ua, ub)
            others = np.setdiff1d(np.arange(b_n), sel)
            assert np.array_equal(ta[others], t_in[others]) and np.all(ua[others] == 7.0)
    assert np.isfinite(ta).any() and not np.array_equal(ta, t_in)


@pytest.mark.parametrize("seed", range(4))
def test_first_rows_match_their_reference(seed):
    """The tables before pass 1, compiled and in numpy: rows by world (a world without any), entries
    with several rows, rows whose pair was in the previous set (their t_min guessed from it) and others
    (held); and without rows."""
    rng = np.random.default_rng(seed)
    b_n, n, n_z, n_t, n_r = 4, 5, 3, 12, 30
    bb = np.sort(rng.integers(0, b_n, n_r))
    bb[bb == 1] = 0
    ii, jj, zz = rng.integers(0, n, n_r), rng.integers(0, n, n_r), rng.integers(0, n_z, n_r)
    prev = rng.uniform(size=(n, n)) < 0.5
    tm_prev = np.where(rng.uniform(size=(n, n_z)) < 0.3, -np.inf, rng.uniform(0.0, 5.0, (n, n_z)))
    for rows in ((bb, ii, jj, zz), tuple(x[:0] for x in (bb, ii, jj, zz))):
        got = first_rows(*rows, prev, tm_prev, b_n, n_t)
        want = first_rows_numpy(*rows, prev, tm_prev, b_n, n_t)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape and np.array_equal(g, w, equal_nan=g.dtype.kind == "f")
        if len(rows[0]):
            assert len(want[8]) and want[9].any() and np.isfinite(want[7]).any()


def test_settle_finds_the_latest_finite_exit_and_who_rolls_again():
    """One world, one CAV (1) yielding to two partners (0, 2) in zone 0: t_next is the later exit of
    the two, interpolated; a partner that never passes the line sets none; the world rolls again
    when its t_min changed, and not when it is done (the watch keeps every decision)."""
    t = np.arange(4) * 0.5
    s_b = np.array([[[0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0], [0.0, 2.0, 4.0, 6.0]]])
    line = np.array([[1.5], [np.inf], [3.5]])
    shift = np.zeros(3)
    row_off = np.array([0, 2], dtype=np.intp)
    ii, jj, zz = np.array([0, 2]), np.array([1, 1]), np.array([0, 0])
    watched = np.zeros((1, 3, 1), dtype=bool)
    watched[0, 1, 0] = True
    watch = TMinWatch(on=True, watched=watched, lo=np.full((1, 3, 1), -np.inf), hi=np.full((1, 3, 1), np.inf),
                      entry=np.full((1, 3, 1), -1, dtype=np.intp), thr=np.zeros((1, 3)), halt=np.zeros((1, 3), dtype=bool))
    no = np.zeros(1, dtype=bool)
    for f in (settle, settle_numpy):
        t_in, t_used = np.full((1, 3, 1), -np.inf), np.empty((1, 3, 1))
        nxt = f(s_b, np.array([0]), line, shift, t, row_off, ii, jj, zz, watch._replace(hi=np.full((1, 3, 1), 0.5)),
                True, no, t_in, t_used)
        assert t_in[0, 1, 0] == 0.875 and np.isneginf(t_in[0, [0, 2], 0]).all()  # 0 out at 0.75 s, 2 at 0.875 s
        assert list(nxt) == [0] and np.isneginf(t_used).all()  # 0.875 > hi: a decision flips
        t_in, t_used = np.full((1, 3, 1), -np.inf), np.empty((1, 3, 1))
        nxt = f(s_b, np.array([0]), line, shift, t, row_off, ii, jj, zz, watch, True, no, t_in, t_used)
        assert len(nxt) == 0 and t_used[0, 1, 0] == 0.875  # done: converged with t_next
        s_never = s_b.copy()
        s_never[0, 2] = 0.0  # partner 2 never reaches its line: only 0's exit counts
        s_never[0, 0] = [0.0, 1.0, 1.0, 2.0]
        t_in = np.full((1, 3, 1), -np.inf)
        f(s_never, np.array([0]), line, shift, t, row_off, ii, jj, zz, watch, False, no, t_in, t_used)
        assert t_in[0, 1, 0] == 1.25


def test_begin_pass_resets_the_worlds_and_the_watch_of_the_worlds_it_rolls(monkeypatch):
    """After a pass mutated everything, begin_pass gives every world the scene's state again, the
    candidate rows their t_min, start 0 to the worlds rolled (-1 to the others, without restart), an
    empty watch log from there and a cleared early-stop record with the held flags; it returns the
    pair rows of the worlds rolled."""
    from coopcli.prediction import early_stop as es_mod

    monkeypatch.setattr(es_mod, "EARLY_STOP_MIN", 0)  # a record with rows on these 3 x 4 slots
    b_n, n, n_z, n_t = 3, 4, 2, 10
    rng = np.random.default_rng(0)
    s0, v0, a0 = rng.uniform(0, 50, n), rng.uniform(0, 10, n), rng.uniform(-1, 1, n)
    valid = np.array([True, True, False, True])
    w0 = new_world(1, s0, v0, a0, valid, 1, np.ones(n))
    w = new_world(b_n, s0, v0, a0, valid, 1, np.ones(n))
    for x in w:
        x[...] = rng.uniform(size=x.shape) < 0.5 if x.dtype == bool else 3
    man = Maneuver(priority=np.zeros((b_n + 1, n, n), dtype=bool), nc=np.zeros((b_n + 1, n, n), dtype=bool),
                   t_min=np.full((b_n + 1, n, n_z), 5.0))
    watched = np.ones((b_n, n, n_z), dtype=bool)
    entry = np.arange(b_n * n * n_z).reshape(watched.shape)
    watch = TMinWatch(on=True, watched=watched, lo=np.zeros(watched.shape), hi=np.zeros(watched.shape), entry=entry,
                      thr=np.ones((entry.size, n_t)), halt=np.ones((entry.size, n_t), dtype=bool))
    bb, ii, jj, zz = np.array([0, 0, 2]), np.array([1, 1, 0]), np.array([0, 3, 3]), np.array([0, 1, 1])
    es = early_stop(True, b_n, bb, ii, jj, zz, np.ones((n, n_z)), -np.ones(n), np.arange(n_t + 1) * 0.2, 2.0, n_t)
    es.k_stop[:], es.row_open[:], es.row_t[:], es.n_open[:] = 1, False, 0.0, 0
    row_off = np.searchsorted(bb, np.arange(b_n + 1)).astype(np.intp)
    t_in = rng.uniform(size=(b_n, n, n_z))
    on = np.zeros(b_n, dtype=np.intp)
    held = np.array([False, True, False])
    mk = marks(True, b_n, n, 2, n_t)
    got = begin_pass(w, w0, True, man, t_in, on, np.array([0, 2]), False, watch, mk.k0, mk.every,
                     np.full(b_n, n_t), es, held, row_off)
    assert got == 3
    for x, x0 in zip(w, w0):
        assert np.array_equal(x, np.broadcast_to(x0, x.shape))
    assert np.array_equal(man.t_min[1:], t_in) and np.all(man.t_min[0] == 5.0)
    assert list(on) == [0, -1, 0]
    assert np.all(np.isnan(watch.thr[entry[[0, 2]].ravel()])) and np.all(watch.thr[entry[1].ravel()] == 1.0)
    assert np.all(np.isneginf(watch.lo[[0, 2]])) and np.all(watch.lo[1] == 0.0)
    assert np.all(es.k_stop == n_t) and es.row_open.all() and np.isinf(es.row_t).all()
    assert list(es.n_open) == [2, 0, 1] and list(es.held) == [False, True, False]


@pytest.mark.parametrize("name", ["crossing", "merge", "roundabout", "same_entry", "bendplatz"])
def test_exit_lines_match_their_reference(name):
    """Each vehicle's exit line per zone, compiled and in numpy, on every route of a map (and an
    invalid slot: no lines)."""
    from pathlib import Path

    from coopcli.map.scenario_io import load_scenario
    from coopcli.prediction.exact import exit_lines, exit_lines_numpy
    from coopcli.scene.index import build_scene_index

    from . import scenes as S

    real = Path(__file__).resolve().parents[2] / "maps" / "real" / "ind" / "bendplatz.json"
    m = load_scenario(real) if name == "bendplatz" else getattr(S, name)()
    idx = build_scene_index(m)
    route = np.arange(idx.n_routes).repeat(2)
    valid = np.ones(len(route), dtype=bool)
    valid[1] = False
    got, want = exit_lines(idx, route, valid, idx.n_zones), exit_lines_numpy(idx, route, valid, idx.n_zones)
    assert got.shape == want.shape and np.array_equal(got, want)
    assert np.isinf(got[1]).all() and (np.isfinite(got).any() or idx.n_zones == 0)


def test_the_early_stop_record_lists_each_worlds_entries_and_their_rows_in_order(monkeypatch):
    """`early_stop` sorts the pair rows by world, yielding CAV and zone (rows of one entry in their
    order given): world b's entries are ent_off[b]:ent_off[b + 1], entry e's rows row_off[e]:row_off[e + 1]
    with each row's partner, exit line and shift; every row open, none stopped. Below EARLY_STOP_MIN
    vehicle slots, or switched off: no rows."""
    from coopcli.prediction import early_stop as es_mod

    monkeypatch.setattr(es_mod, "EARLY_STOP_MIN", 0)
    for seed in range(4):
        _, line, shift, t, _, ii, jj, zz, _, _, _ = _case(seed)
        rng = np.random.default_rng(seed)
        b_n, n_t = 5, len(t) - 1
        bb = rng.integers(0, b_n, len(ii))  # in any order
        es = early_stop(True, b_n, bb, ii, jj, zz, line, shift, t, 2.5, n_t)
        order = np.lexsort((zz, jj, bb))
        rows = [(bb[r], jj[r], zz[r], ii[r]) for r in order]
        got = []
        for b in range(b_n):
            for e in range(es.ent_off[b], es.ent_off[b + 1]):
                for r in range(es.row_off[e], es.row_off[e + 1]):
                    got.append((b, es.ent_j[e], es.ent_z[e], es.row_i[r]))
                    assert es.row_line[r] == line[es.row_i[r], es.ent_z[e]] and es.row_shift[r] == shift[es.row_i[r]]
        assert got == rows
        keys = [(b, j, z) for b, j, z, _ in rows]
        assert len(es.ent_j) == len(set(keys)) and es.row_off[-1] == len(rows)
        assert es.on and list(es.n_open) == list(np.bincount(bb, minlength=b_n)) and es.row_open.all()
        assert np.all(es.k_stop == n_t) and np.isinf(es.row_t).all() and es.a_max == 2.5
        assert not early_stop(False, b_n, bb, ii, jj, zz, line, shift, t, 2.5, n_t).on
        monkeypatch.setattr(es_mod, "EARLY_STOP_MIN", b_n * len(shift) + 1)
        off = early_stop(True, b_n, bb, ii, jj, zz, line, shift, t, 2.5, n_t)
        assert not off.on and len(off.row_i) == 0 and list(off.ent_off) == [0] * (b_n + 1)
        monkeypatch.setattr(es_mod, "EARLY_STOP_MIN", 0)
