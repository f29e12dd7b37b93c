"""THE step (coopcli.scene.step): the compiled kernel against its numpy reference, and the
perception lookups against the dense `perceive` tables they replace."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.scene.cav import CAVParams
from coopcli.scene.index import build_scene_index
from coopcli.scene.perception import map_tables, perceive, regions, step_tables
from coopcli.scene.step import Maneuver, TMinWatch, new_work, new_world, refresh_regions, step, step_worlds
from coopcli.scene.step_numpy import refresh_numpy, step_numpy
from coopcli.scene.world import HDVValues, WorldModel, step_consts, vehicle_params
from coopcli.simulation.scenario_sampling import sample_scenario

MAPS = Path(__file__).resolve().parents[2] / "maps"
NAMES = ("main-road", "roundabout-4", "t-junction", "narrowing", "right-before-left")


@pytest.fixture(scope="module", params=NAMES)
def scene(request):
    m = load_scenario(MAPS / f"{request.param}.json")
    idx = build_scene_index(m)
    return m, idx, step_tables(idx)


def test_perception_regions_give_the_perceive_tables(scene):
    m, idx, tb = scene
    mt = map_tables(idx)
    for seed in range(4):
        sc = sample_scenario(idx, np.array([r.s_exit for r in m.routes]), seed, 10)
        rng = np.random.default_rng(seed)
        s = sc.s + rng.uniform(0, 60, sc.n)  # vehicles further on, past diverges
        valid = rng.uniform(size=sc.n) < 0.9
        per = perceive(idx, mt, sc.route, s, valid)
        u = tb.region_set[sc.route, regions(tb, sc.route, s)]
        n = sc.n
        pair = valid[:, None] & valid[None, :] & ~np.eye(n, dtype=bool)
        conflict = tb.conflict_u[sc.route[:, None], u[None, :]] & pair[..., None]
        np.testing.assert_array_equal(conflict, per.conflict)
        np.testing.assert_array_equal(tb.prio_u[sc.route[:, None], u[None, :]] & conflict, per.j_prio)
        np.testing.assert_array_equal(np.where(valid[:, None], tb.stop_u[u], 0), np.where(valid[:, None], per.j_stop, 0))
        np.testing.assert_array_equal(np.where(valid[:, None], tb.target_u[u], 0), np.where(valid[:, None], per.j_target, 0))


def _random_world(m, idx, tb, seed: int, b_n: int):
    """B worlds of one sampled scene, mixed CAVs/HDVs/external vehicles with per-driver values,
    reaction lags, random priority sets, NC lists and t_min, perceived-distance noise."""
    rng = np.random.default_rng(seed)
    sc = sample_scenario(idx, np.array([r.s_exit for r in m.routes]), seed, 10)
    n, n_z = sc.n, tb.own_stop.shape[1]
    cav = rng.uniform(size=n) < 0.6
    dr = sc.drivers
    hdv = HDVValues(a=1.0, b=1.5, T=dr.T, s0=2.0, b_max=9.0, stop_margin=1.0, speed_factor=dr.speed_factor,
                    t_c=dr.t_c, t_f=dr.t_f, a_reach=1.5)
    lag = rng.integers(0, 4, n)
    external = rng.uniform(size=n) < 0.2
    vp = vehicle_params(cav, CAVParams(), hdv, sc.route, sc.length, lag, np.full(n, 1e9), tb, external=external)
    w = new_world(b_n, sc.s, sc.v, np.zeros(n), np.ones(n, dtype=bool), int(lag.max()) + 1)
    w.s[:] += rng.uniform(-3, 3, (b_n, n))
    pri = rng.uniform(size=(b_n + 1, n, n)) < 0.15
    pri &= cav[None, :, None] & cav[None, None, :] & ~np.eye(n, dtype=bool)[None]
    pri &= ~pri.transpose(0, 2, 1)
    nc = (rng.uniform(size=(b_n + 1, n, n)) < 0.1) & cav[None, :, None] & cav[None, None, :]
    t_min = np.where(rng.uniform(size=(b_n + 1, n, n_z)) < 0.2, rng.uniform(0, 8, (b_n + 1, n, n_z)), -np.inf)
    man = Maneuver(priority=pri, nc=nc, t_min=t_min)
    consts = step_consts(WorldModel(), 0.1, v_floor=0.1, impatience=0.3, gap_weight=0.2, v_ref=50 / 3.6)
    return vp, w, man, consts


def test_regions_from_any_region_in_force_are_found_from_scratch(scene):
    """The compiled search starts at the region in force; whatever that holds (a vehicle moved back by a
    reinsertion, another route's region, values past the table, a position exactly at a breakpoint, NaN),
    the region is the one the numpy reference finds from the first breakpoint."""
    m, idx, tb = scene
    vp, w1, _, _ = _random_world(m, idx, tb, 0, 6)
    rng = np.random.default_rng(7)
    n, m_bp = w1.s.shape[1], tb.bp.shape[1]
    for trial in range(40):
        w1.s[:] = rng.uniform(-20, 1.2 * float(np.max(idx.length)), w1.s.shape)
        on_bp = rng.uniform(size=n) < 0.3  # exactly at one of the route's breakpoints (`at`)
        for i in np.nonzero(on_bp & (tb.n_bp[vp.route] > 0))[0]:
            w1.s[trial % 6, i] = tb.bp[vp.route[i], rng.integers(0, tb.n_bp[vp.route[i]])]
        w1.s[rng.uniform(size=w1.s.shape) < 0.03] = np.nan
        w1.region[:] = rng.integers(0, 2 * m_bp + 4, w1.region.shape)
        w2 = type(w1)(*(x.copy() for x in w1))
        for b in range(w1.s.shape[0]):
            refresh_regions(tb, vp, w1, b)
            refresh_numpy(tb, vp, w2, b)
        np.testing.assert_array_equal(w1.region, w2.region)
        w1.s[:] += rng.uniform(0, 8, w1.s.shape)  # moved on from a region in force: found on from there
        w2 = type(w1)(*(x.copy() for x in w1))
        for b in range(w1.s.shape[0]):
            refresh_regions(tb, vp, w1, b)
            refresh_numpy(tb, vp, w2, b)
        np.testing.assert_array_equal(w1.region, w2.region)


@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_numpy_reference(scene, seed):
    m, idx, tb = scene
    b_n = 4
    vp, w1, man, c = _random_world(m, idx, tb, seed, b_n)
    w2 = type(w1)(*(x.copy() for x in w1))
    rng = np.random.default_rng(100 + seed)
    mrow = np.arange(1, b_n + 1)
    for b in range(b_n):
        refresh_regions(tb, vp, w1, b)
        refresh_numpy(tb, vp, w2, b)
    np.testing.assert_array_equal(w1.region, w2.region)
    for k in range(150):
        pf = np.exp(0.05 * rng.standard_normal((b_n, vp.route.shape[0])))
        w1.a_ext[:] = w2.a_ext[:] = rng.uniform(-4, 2, (b_n, vp.route.shape[0]))
        step(tb, vp, c, w1, man, mrow, pf, k * 0.1, k)
        step_numpy(tb, vp, c, w2, man, mrow, pf, k * 0.1, k)
        if k % 2 == 1:
            for b in range(b_n):
                refresh_regions(tb, vp, w1, b)
                refresh_numpy(tb, vp, w2, b)
        for f in w1._fields:
            np.testing.assert_array_equal(getattr(w1, f), getattr(w2, f), err_msg=f"{f} at step {k}")
    assert np.any(w1.s != w2.s * 0)  # the worlds moved
    assert np.any(w1.lead >= 0) and np.any(vp.external)  # leaders and external slots were exercised


@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_the_numpy_reference_with_slots_out_of_the_scene(scene, seed):
    """Slots without a vehicle (left the scene, or not yet in it), CAVs among them with a zone still
    ahead and a t_min there (the kernel skips the decisions of the others): every field as the reference,
    a_buf (their own commands, which read their halt lines) included."""
    m, idx, tb = scene
    b_n = 3
    vp, w1, man, c = _random_world(m, idx, tb, seed, b_n)
    rng = np.random.default_rng(200 + seed)
    out = rng.uniform(size=w1.valid.shape) < 0.4
    w1.valid[:] = ~out
    w1.v[out] = 0.0
    man.t_min[:] = np.where(rng.uniform(size=man.t_min.shape) < 0.5, rng.uniform(0, 15, man.t_min.shape), -np.inf)
    w2 = type(w1)(*(x.copy() for x in w1))
    mrow = np.arange(1, b_n + 1)
    pf = np.ones((b_n, vp.route.shape[0]))
    halted = False
    for k in range(100):
        if k % 2 == 0:
            for b in range(b_n):
                refresh_regions(tb, vp, w1, b)
                refresh_numpy(tb, vp, w2, b)
        step(tb, vp, c, w1, man, mrow, pf, k * 0.1, k)
        step_numpy(tb, vp, c, w2, man, mrow, pf, k * 0.1, k)
        for f in w1._fields:
            np.testing.assert_array_equal(getattr(w1, f), getattr(w2, f), err_msg=f"{f} at step {k}")
        # an out-of-scene CAV's own command (standing, no leader) below IDM's free-road a: its t_min halt line
        halted |= bool(np.any(out & vp.cav & ~vp.external & (w1.a_buf[:, k % w1.a_buf.shape[1]] < vp.a)))
    assert np.any(out & vp.cav) and np.any(out & ~vp.cav)
    assert halted


@pytest.mark.parametrize("engine", ["kernel", "numpy"])
def test_an_external_vehicle_applies_its_given_acceleration_and_is_seen_by_the_others(engine):
    # two cars on one route of the t-junction: the leader (slot 0) is driven from outside and brakes
    # to a stand; the follower (slot 1) is an HDV of the step and must not run into it
    m = load_scenario(MAPS / "t-junction.json")
    idx = build_scene_index(m)
    tb = step_tables(idx)
    hdv = HDVValues(a=1.0, b=1.5, T=1.0, s0=2.0, b_max=9.0, stop_margin=1.0, speed_factor=1.0, t_c=5.0, t_f=3.0,
                    a_reach=1.5)
    n = 2
    vp = vehicle_params(np.zeros(n, bool), CAVParams(), hdv, np.zeros(n, np.intp), np.full(n, 4.5), np.zeros(n, np.intp),
                        np.full(n, 1e9), tb, external=np.array([True, False]))
    assert vp.known.tolist() == [False, True]  # an external vehicle's decisions are not what it does
    w = new_world(1, np.array([40.0, 25.0]), np.array([8.0, 8.0]), np.zeros(n), np.ones(n, bool))
    consts = step_consts(WorldModel(), 0.1, v_floor=0.1)
    man = Maneuver(priority=np.zeros((1, n, n), bool), nc=np.zeros((1, n, n), bool),
                   t_min=np.full((1, n, tb.own_stop.shape[1]), -np.inf))
    fn, refresh = (step, refresh_regions) if engine == "kernel" else (step_numpy, refresh_numpy)
    refresh(tb, vp, w, 0)
    v_ref = 8.0
    for k in range(60):
        w.a_ext[0, 0] = -3.0 if k < 40 else 0.5
        fn(tb, vp, consts, w, man, np.zeros(1, np.intp), np.ones((1, n)), 0.1 * k, k)
        assert w.a[0, 0] == w.a_ext[0, 0]  # as given: no jerk limit, no reaction lag
        v_ref = max(v_ref + w.a[0, 0] * 0.1, 0.0)
        assert w.v[0, 0] == pytest.approx(v_ref)  # THE ballistic integration of the given acceleration
        assert w.lead[0].tolist() == [-1, 0]  # the follower sees the external vehicle as its leader
        assert w.s[0, 0] - w.s[0, 1] - 4.5 > 0.5  # and keeps away from it
    assert w.v[0, 1] < 1.0 and w.a[0, 1] != 0.5  # it braked for it, on its own command


def _twins_and_alone(scene, seed, share=1, trust=False):
    """Worlds of one state whose maneuver rows differ in a few entries, stepped together (as twins of the
    first, or of another world stepped before them, `step_worlds`) and each alone: they must agree, t_min
    watch records included. share: rows 2, 3, ... turn round the pairs of one CAV each, share rows in a
    row the same CAV. trust: the work trusts copies (`StepWork.trust`: a world that took its reference's
    state is its twin in the next step uncompared; between steps this loop changes every world alike).
    Returns the twin world-steps, those whose step parted the twin from the first world, the world-steps
    that are twins of a world other than the first only, and the worlds a step made copies."""
    m, idx, tb = scene
    b_n, n_t = 6, 120
    vp, w1, man, c = _random_world(m, idx, tb, seed, b_n)
    rng = np.random.default_rng(200 + seed)
    n, n_z = vp.route.shape[0], tb.own_stop.shape[1]
    for b in range(1, b_n):
        for x in w1:
            x[b] = x[0]
    cavs = np.nonzero(vp.cav & ~vp.external)[0]  # (an external CAV applies a_ext)
    on_route = np.zeros((n, n_z), dtype=bool)  # (i, z): zone z is on i's route
    for i in range(n):
        on_route[i, tb.route_zones[vp.route[i], :tb.n_route_zones[vp.route[i]]]] = True
    first = np.triu(rng.uniform(size=(n, n)) < 0.5, 1)  # row 1: every CAV pair ordered
    man.priority[1] = (first | ~first.T) & ~np.eye(n, dtype=bool) & vp.cav[:, None] & vp.cav[None, :]
    man.nc[1] = False
    man.t_min[1] = -np.inf
    for r in range(2, b_n + 1):  # row 1 with one CAV's pairs turned round, from row 3 on that CAV held until 2 r [s]
        man.priority[r] = man.priority[1]
        man.nc[r] = man.nc[1]
        man.t_min[r] = man.t_min[1]
        i = cavs[(r // share) % len(cavs)]
        man.priority[r, i, cavs], man.priority[r, cavs, i] = man.priority[1, cavs, i], man.priority[1, i, cavs]
        man.priority[r, i, i] = False
        man.t_min[r, i] = np.where(on_route[i] & (r > 2), 2.0 * r, -np.inf)
    watched = np.repeat((on_route & vp.cav[:, None])[None], b_n, axis=0)  # the CAVs' zones
    watched[b_n - 1, rng.choice(cavs)] = False
    entry = np.full(watched.shape, -1, dtype=np.intp)
    entry[watched] = np.arange(int(watched.sum()))

    def new_watch():
        e = int(watched.sum())
        return TMinWatch(True, watched, np.full(watched.shape, -np.inf), np.full(watched.shape, np.inf), entry,
                         np.full((e, n_t), np.nan), np.zeros((e, n_t), dtype=bool))

    w2 = type(w1)(*(x.copy() for x in w1))
    watch1, watch2 = new_watch(), new_watch()
    work = new_work(n, n_z, b_n, trust)
    alone = new_work(n, n_z, b_n) if trust else work  # (copies of w1's worlds are no copies in w2)
    mrow = np.arange(1, b_n + 1)
    for b in range(b_n):
        refresh_regions(tb, vp, w1, b)
        refresh_regions(tb, vp, w2, b)
    def same_state(b, r):  # world b's state is world r's (lead: only written by a step)
        return all(np.array_equal(x[b], x[r]) for f, x in zip(w1._fields, w1) if f != "lead")

    twins = parted = chained = copies = 0
    held = cavs[seed % len(cavs)]
    for k in range(n_t):
        pf = np.repeat(np.exp(0.05 * rng.standard_normal((1, n))), b_n, axis=0)
        # from step 40 on world 0 is left as it is: world 1 is the first, the others start as its twins
        # again (the twins' table is built anew)
        sel = np.arange(b_n) if k < 40 else np.arange(1, b_n)
        if k == 40:
            for x, y in zip(w1, w2):
                x[2:] = x[1]
                y[2:] = y[1]
        # a t_min changed between steps (as `exact._hold_dynamic` does): a CAV held in world 0 for a while
        man.t_min[1, held] = np.where(on_route[held] & (20 <= k < 30), np.inf, -np.inf)
        twin = [b for b in sel[1:] if same_state(b, sel[0])]
        chained += sum(any(same_state(b, q) for q in sel[1:p]) for p, b in enumerate(sel[1:], 1) if b not in twin)
        step_worlds(tb, vp, c, w1, man, mrow, pf, k * 0.1, k, sel, len(sel), work, watch1)
        copies += int(np.sum(work.cp_k == k))
        twins += len(twin)
        parted += sum(not same_state(b, sel[0]) for b in twin)
        for b in sel:
            step_worlds(tb, vp, c, w2, man, mrow, pf, k * 0.1, k, np.array([b]), 1, alone, watch2)
        for f in w1._fields:
            np.testing.assert_array_equal(getattr(w1, f), getattr(w2, f), err_msg=f"{f} at step {k}")
        for f in ("lo", "hi", "thr", "halt"):
            np.testing.assert_array_equal(getattr(watch1, f), getattr(watch2, f), err_msg=f"watch {f} at step {k}")
    assert np.any(np.isfinite(watch1.thr))  # t_min decisions were logged
    return twins, parted, chained, copies


def test_twin_worlds_step_as_each_alone(scene):
    counts = np.array([_twins_and_alone(scene, seed) for seed in range(3)])
    assert np.all(counts[:, 0] > 0) and counts[:, 1].sum() > 0  # twins were stepped, some parted from the first


def test_copies_trusted_as_twins_step_as_each_alone(scene):
    """A world that took its reference's new state is stepped as its twin in the next step without
    comparing the two states (the caller promised to change both alike between steps): still as alone."""
    counts = np.array([_twins_and_alone(scene, seed, share=share, trust=True) for seed in range(3) for share in (1, 2)])
    assert counts[:, 3].sum() > 0 and counts[:, 1].sum() > 0  # copies were made (and trusted), some twins parted


def test_worlds_parted_from_the_first_step_as_twins_of_each_other(scene):
    """Rows that turn round the same CAV's pairs part from the first world together: the later world
    is stepped as the earlier one's twin (its t_min differs), and as alone."""
    counts = np.array([_twins_and_alone(scene, seed, share=2) for seed in range(3)])
    assert counts[:, 2].sum() > 0  # twins of a world other than the first were stepped


@pytest.mark.parametrize("name", ("main-road", "roundabout-4", "t-junction", "right-before-left"))  # (narrowing: no
# single pair of its sampled scenes changes a decision within the 8 s, so it could not see a wrong table)
def test_a_twin_of_a_new_first_world_finds_its_vehicles_against_that_world(name):
    """Rows 1 and 3 are the same set, row 2 differs from them in one CAV pair only. Worlds 0-2 (rows 1-3)
    step from one state; from step 30 on world 0 is left out, so world 1 is the first world and world 2,
    put into world 1's state, its twin. World 2's vehicles that decide anew must now be found against row
    2 (the pair's two CAVs), not against row 1 (none): stepped together, it steps as alone."""
    m = load_scenario(MAPS / f"{name}.json")
    idx = build_scene_index(m)
    tb = step_tables(idx)
    parted = 0
    for seed in range(4):
        vp, w0, man, c = _random_world(m, idx, tb, seed, 3)
        n, n_z = vp.route.shape[0], tb.own_stop.shape[1]
        cavs = [int(i) for i in np.nonzero(vp.cav & ~vp.external)[0]]
        for x in w0:
            x[1:] = x[0]
        man.nc[:] = False
        man.t_min[:] = -np.inf
        base = np.triu(np.ones((n, n), dtype=bool), 1) & vp.cav[:, None] & vp.cav[None, :]
        off = TMinWatch(False, np.zeros((3, n, n_z), dtype=bool), np.zeros((3, n, n_z)), np.zeros((3, n, n_z)),
                        np.zeros((3, n, n_z), dtype=np.intp), np.zeros((0, 1)), np.zeros((0, 1), dtype=bool))
        for a, b in [(a, b) for a in cavs for b in cavs if a < b]:
            man.priority[1] = man.priority[3] = base
            man.priority[2] = base
            man.priority[2, a, b], man.priority[2, b, a] = False, True
            w1 = type(w0)(*(x.copy() for x in w0))
            for k in range(3):
                refresh_regions(tb, vp, w1, k)
            w2 = type(w1)(*(x.copy() for x in w1))
            work = new_work(n, n_z, 3)
            mrow = np.arange(1, 4)
            pf = np.ones((3, n))
            for k in range(80):
                sel = np.arange(3) if k < 30 else np.arange(1, 3)
                if k == 30:
                    for x, y in zip(w1, w2):
                        x[2] = x[1]
                        y[2] = y[1]
                step_worlds(tb, vp, c, w1, man, mrow, pf, k * 0.1, k, sel, len(sel), work, off)
                for q in sel:
                    step_worlds(tb, vp, c, w2, man, mrow, pf, k * 0.1, k, np.array([q]), 1, new_work(n, n_z, 3), off)
                for f in w1._fields:
                    np.testing.assert_array_equal(getattr(w1, f), getattr(w2, f), err_msg=f"{f} at step {k}, pair {a, b}")
                parted += k > 30 and not np.array_equal(w2.s[1], w2.s[2])
    assert parted > 0  # the pair's orientation made worlds 1 and 2 part: the test can see a wrong table
