"""The compiled engines (`predict(..., engine="numba")`) against their numpy references.

IDM + rule gap acceptance runs the step engine (`scene.step` vs `scene.step_numpy`): bit for bit.
The other drivers run the features engine (`rollout_numba` vs `_rollout_numpy`) in scenes of HDVs
only, and THE step with the HDVs as external slots moved by the driver's command where there are
CAVs (`rollout_numba.command` vs `rollout.NumpyCommands`): both evaluate the MLPs with THE forward
pass (`models.mlp_forward`), so MLP_acc drivers agree bit for bit; IDM runs in float64 in the
kernel (numpy: float32 up to its 1 / (2 sqrt(a b)) factor), so IDM drivers agree to 1e-4 with
identical flags. The behaviour scenes run twice: as written (CAVs) and with every vehicle an HDV.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM, IDMParams
from coopcli.models.mlp import MLP, MLPAcc, MLPGap
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES, GAP_INPUT_SETS, Driver
from coopcli.prediction.priority_sets import from_pairs
from coopcli.prediction.rollout import predict
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state

from . import scenes as S
from .random_scenes import random_sets, random_state

pytest.importorskip("numba")

V = 50 / 3.6
TOL = 1e-4  # [m], [m/s], [s]
_RNG = np.random.default_rng(7)
MLP_DRIVER = Driver(MLPAcc(MLP.random(len(ACC_FEATURE_NAMES), 1, _RNG)), MLPGap(MLP.random(len(GAP_FEATURE_NAMES), 1, _RNG)))
DRIVERS = {
    "idm": Driver(IDM(), RuleGapAcceptance()),
    "mlp": MLP_DRIVER,
    "idm+mlp_gap": Driver(IDM(), MLP_DRIVER.gap),
    "mlp_acc+rule": Driver(MLP_DRIVER.acc, RuleGapAcceptance()),
    # MLP_gap with the follow-up flag as fifth input (GAP_INPUT_SETS["follow-up"])
    "idm+mlp_gap_follow_up": Driver(IDM(), MLPGap(MLP.random(5, 1, _RNG), GAP_INPUT_SETS["follow-up"])),
}
FLAGS = ("overlap", "zone_conflict", "collision", "unfulfilled", "any_unfulfilled", "order",
         "zone_entered", "zone_exited", "feasible")


def bitwise(drv: str) -> bool:
    """The engines agree bit for bit: the step engine (IDM + rule) and the MLP_acc drivers."""
    return drv == "idm" or type(DRIVERS[drv].acc) is MLPAcc


def assert_agree(a, b, tol: float = TOL, flags: bool = True) -> None:
    for f in ("s", "v", "a", "v_max"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=tol, err_msg=f)
    for f in ("time_loss", "switching_cost", "cost"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=tol, err_msg=f)
    if not flags:
        return
    for f in FLAGS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    both = a.zone_entered
    np.testing.assert_allclose(a.zone_entry_t[both], b.zone_entry_t[both], rtol=0, atol=tol)
    assert np.array_equal(a.zone_rank[both], b.zone_rank[both])
    assert np.array_equal(a.route, b.route) and np.array_equal(a.weights, b.weights)


def both_engines(idx, st, sets, driver, **kw):
    return (predict(idx, st, sets, driver, engine="numba", **kw),
            predict(idx, st, sets, driver, engine="numpy", **kw))


_MAPS = {"crossing": S.crossing(), "merge": S.merge(), "roundabout": S.roundabout(), "same_entry": S.same_entry()}
for _name in ("main-road", "t-junction", "roundabout-4", "right-before-left", "narrowing"):
    _MAPS[_name] = S.shipped(_name)  # a missing shipped map is an error, not a map fewer
_INDEX = {k: build_scene_index(m) for k, m in _MAPS.items()}
_INDEX_BY_ID = {id(_MAPS[k]): v for k, v in _INDEX.items()}


# --- behaviour scenes (tests/prediction/test_behaviour.py, test_flags.py) -------------------------

def _main_side(name):
    if name is None:
        return _MAPS["crossing"], "z0", "main", "side"
    from coopcli.map.scenario import ZoneKind

    m = _MAPS[name]
    return (m, *S.find_pair(m, ZoneKind.CROSSING, major_high=True))


def _behaviour_cases():
    """(id, map, vehicles, run kwargs)."""
    cases = []
    for name in (None, "main-road", "t-junction"):
        if name is not None and name not in _MAPS:
            continue
        m, z, hi, lo = _main_side(name)
        cases.append((f"yield-{name}", m, [(hi, S.s_before(m, z, hi, 70.0), V), (lo, S.s_before(m, z, lo, 15.0), 6.0)], {}))
        cases.append((f"pair-{name}", m, [(hi, S.s_before(m, z, hi, 40.0), V), (lo, S.s_before(m, z, lo, 30.0), 8.0)],
                      dict(sets=[[], [(1, 0)], [(0, 1)]], keep_previous_for=0.0)))
        cases.append((f"keep-{name}", m, [(hi, S.s_before(m, z, hi, 40.0), V), (lo, S.s_before(m, z, lo, 30.0), 8.0)],
                      dict(sets=[[], [(1, 0)]], keep_previous_for=1.0, previous_set=from_pairs([[(0, 1)]], 2)[0])))
    rb = _MAPS["roundabout"]
    cases.append(("roundabout", rb, [("circ", S.s_before(rb, "z0", "circ", 35.0), 8.0),
                                     ("entry", S.s_before(rb, "z0", "entry", 12.0), 6.0)], {}))
    for scene in ("crossing", "merge", "roundabout"):
        m = _MAPS[scene]
        low, high = ("side", "main") if scene != "roundabout" else ("entry", "circ")
        veh = [(low, S.s_before(m, "z0", low, d), v) for d, v in ((10.0, 6.0), (22.0, 8.0), (36.0, 10.0))]
        veh += [(high, S.s_before(m, "z0", high, d), V) for d in (30.0, 60.0)]
        cases.append((f"queue-{scene}", m, veh, dict(sets=[[], [], []])))
    mg = _MAPS["merge"]
    cases.append(("merge-follow", mg, [("side", S.s_before(mg, "z0", "side", 5.0), 6.0),
                                       ("main", S.s_before(mg, "z0", "main", 100.0), V)], {}))
    se = _MAPS["same_entry"]
    cases.append(("free-flow", se, [("straight", 110.0, V), ("right", 10.0, V)], {}))
    c = _MAPS["crossing"]
    ss, _ = S.lines(c, "z0", "main")
    cases.append(("forced-into-zone", c, [("main", ss + 1.0, 1.0), ("side", S.s_before(c, "z0", "side", 3.0), V)], {}))
    cases.append(("unfulfilled", c, [("main", 2.0, 2.0), ("side", S.s_before(c, "z0", "side", 20.0), 8.0)],
                  dict(sets=[[], [(0, 1)]], horizon=6.0, keep_previous_for=0.0)))
    veh = [("main", S.s_before(c, "z0", "main", 40.0), V), ("side", S.s_before(c, "z0", "side", 10.0), 2.0)]
    cases.append(("t_slow+switching", c, veh, dict(t_slow=[0.0, 20.0], sets=[[], [(1, 0)]], keep_previous_for=0.0,
                                                   previous_order=np.array([[False, True], [False, False]]))))
    veh = [("main", S.s_before(c, "z0", "main", 70.0), V), ("side", S.s_before(c, "z0", "side", 15.0), 6.0)]
    cases.append(("nc-list", c, veh, dict(nc=np.array([[False, False], [True, False]]))))
    cases.append(("hdv", rb, [("circ", S.s_before(rb, "z0", "circ", 30.0), 8.0), ("entry", S.s_before(rb, "z0", "entry", 15.0), 6.0)],
                  dict(is_cav=[True, False], sets=[[], []])))
    cases.append(("keep-whole-horizon", c, veh, dict(sets=[[], [(1, 0)]], horizon=2.0, keep_previous_for=3.0)))
    cases.append(("dt-0.05", c, veh, dict(sets=[[], [(1, 0)]], dt=0.05, horizon=6.0)))
    for name in ("right-before-left", "narrowing", "roundabout-4"):
        if name not in _MAPS:
            continue
        m = _MAPS[name]
        z, hi, lo = S.find_pair(m)
        cases.append((name, m, [(hi, S.s_before(m, z, hi, 20.0), 10.0), (lo, S.s_before(m, z, lo, 15.0), 6.0)], {}))
    return cases


_CASES = _behaviour_cases()


def _run(m, veh, kw, driver, engine, hdvs_only=False):
    """S.run with the scene index built once per map (hdvs_only: every vehicle an HDV)."""
    idx = _INDEX_BY_ID[id(m)]
    kw = dict(kw)
    if hdvs_only:
        kw["is_cav"] = [False] * len(veh)
        kw.pop("nc", None)  # NC lists hold CAVs only
    rid = m.route_index()
    extra = {k: kw.pop(k) for k in ("is_cav", "t_slow", "nc") if k in kw}
    st = make_state([rid[r] for r, _, _ in veh], [s for _, s, _ in veh], [v for _, _, v in veh], len(m.routes), **extra)
    sets = from_pairs(kw.pop("sets", [[]]), st.n)
    return predict(idx, st, sets, driver, engine=engine, **kw)


@pytest.mark.parametrize("hdvs_only", [False, True], ids=["as-written", "hdvs-only"])
@pytest.mark.parametrize("case", _CASES, ids=[c[0] for c in _CASES])
@pytest.mark.parametrize("drv", sorted(DRIVERS))
def test_engines_agree_on_the_behaviour_scenes(case, drv, hdvs_only):
    _, m, veh, kw = case
    a = _run(m, veh, kw, DRIVERS[drv], "numba", hdvs_only)
    b = _run(m, veh, kw, DRIVERS[drv], "numpy", hdvs_only)
    assert_agree(a, b)
    if bitwise(drv):  # the kernel repeats the numpy arithmetic operation by operation
        assert np.array_equal(a.s, b.s) and np.array_equal(a.v, b.v) and np.array_equal(a.a, b.a)


# --- random scenes --------------------------------------------------------------------------------

SEEDS = range(12)


def _random_case(name: str, seed: int):
    m, idx = _MAPS[name], _INDEX[name]
    rng = np.random.default_rng(1000 * seed + 17)
    st = random_state(m, idx, rng, int(rng.integers(2, 11)))
    sets = random_sets(idx, st, rng, 6)
    prev = sets[int(rng.integers(0, 6))]
    return idx, st, sets, dict(horizon=12.0, previous_set=prev, keep_previous_for=float(rng.choice([0.0, 1.0])))


@pytest.mark.parametrize("name", sorted(_MAPS))
@pytest.mark.parametrize("drv", ["idm", "mlp", "idm+mlp_gap"])
def test_engines_agree_on_random_scenes(name, drv):
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        a, b = both_engines(idx, st, sets, DRIVERS[drv], **kw)
        assert_agree(a, b)
        if bitwise(drv):
            assert np.array_equal(a.s, b.s) and np.array_equal(a.v, b.v) and np.array_equal(a.a, b.a)


@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4"])
def test_a_pass_whose_t_min_decisions_stay_is_skipped_exactly(name, monkeypatch):
    """The compiled step engine skips the next pass of a candidate whose new t_min leave every t_min
    decision of the pass as it was (`scene.step.TMinWatch`: it would roll out the same); the numpy
    reference rolls every pass. Same rollouts and t_min, on scenes whose previous plan's t_min drifted
    a little (as the simulator's next cycle sees them), and the compiled engine rolled fewer worlds."""
    from coopcli.prediction import exact

    worlds = {"numba": 0, "numpy": 0}

    def counted(run, key):
        def wrapped(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, start, *rest):
            worlds[key] += int(np.sum(start >= 0))  # the worlds the pass rolls (of the B candidates)
            return run(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, start, *rest)
        return wrapped

    rng = np.random.default_rng(3)
    cases = []
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        first = predict(idx, st, kw["previous_set"][None], DRIVERS["idm"], horizon=12.0)
        tm = first.t_min[0] + rng.normal(0.0, 1e-3, first.t_min[0].shape)  # -inf stays -inf
        cases.append((idx, st, sets, dict(kw, previous_t_min=tm)))
    monkeypatch.setattr(exact, "fixed_point", exact._fixed_point)  # its passes in Python: the calls of roll seen
    monkeypatch.setattr(exact, "roll", counted(exact.roll, "numba"))
    monkeypatch.setattr(exact, "roll_numpy", counted(exact.roll_numpy, "numpy"))
    for idx, st, sets, kw in cases:
        a, b = both_engines(idx, st, sets, DRIVERS["idm"], **kw)
        for f in ("s", "v", "a", "t_min"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert worlds["numba"] < worlds["numpy"]


@pytest.mark.parametrize("drv", ["idm", "mlp"])
@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4"])
def test_a_pass_ended_early_changes_no_result(name, drv, monkeypatch):
    """The compiled step engine stops stepping a world once its next pass is certain and its partners'
    exits are known (`prediction.early_stop`); the numpy reference rolls every pass to the end. Same
    rollouts and t_min on the random scenes, and some worlds did stop early (the scenes are small: the
    size below which passes run to the end is set to 0)."""
    from coopcli.prediction import early_stop, exact

    monkeypatch.setattr(early_stop, "EARLY_STOP_MIN", 0)
    run, stopped = exact.roll, []

    def counted(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, *out):
        run(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, *out)
        stopped.append(int(np.sum(es.k_stop < n_t)))  # worlds stepped to fewer than the n_t steps

    monkeypatch.setattr(exact, "fixed_point", exact._fixed_point)
    monkeypatch.setattr(exact, "roll", counted)
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        a, b = both_engines(idx, st, sets, DRIVERS[drv], **kw)
        for f in ("s", "v", "a", "t_min"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), (seed, f)
    assert sum(stopped) > 0


@pytest.mark.parametrize("drv", ["idm", "mlp"])
@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4"])
def test_a_pass_restarted_at_a_mark_changes_no_result(name, drv, monkeypatch):
    """A pass after the first restarts a candidate at the last mark before its first t_min decision
    that can flip (`prediction.restart`), keeping the samples of the pass before up to there; the numpy
    reference rolls every pass from 0. Same rollouts and t_min on the random scenes (fresh and with a
    previous plan, whose pass 1 holds, and with passes that end early), and some worlds did restart
    past sample 0."""
    from coopcli.prediction import early_stop, exact

    monkeypatch.setattr(early_stop, "EARLY_STOP_MIN", 0)
    run, restarted = exact.roll, []

    def counted(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, start, *out):
        run(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, watch, es, start, *out)
        restarted.append(int(np.sum(start > 0)))

    monkeypatch.setattr(exact, "fixed_point", exact._fixed_point)
    monkeypatch.setattr(exact, "roll", counted)
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        for case in (kw, dict(kw, previous_set=None)):
            a, b = both_engines(idx, st, sets, DRIVERS[drv], **case)
            for f in ("s", "v", "a", "v_max", "t_min"):
                assert np.array_equal(getattr(a, f), getattr(b, f)), (seed, f)
    assert sum(restarted) > 0


@pytest.mark.parametrize("drv", ["idm", "mlp"])
@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4"])
def test_the_compiled_pass_loop_is_its_python_loop(name, drv, monkeypatch):
    """`exact.fixed_point` (all passes in one compiled call) predicts bit for bit what its Python
    function does (the same loop calling the compiled pieces one by one), with passes that end early
    and restart (the size below which passes run to the end set to 0)."""
    from coopcli.prediction import early_stop, exact

    monkeypatch.setattr(early_stop, "EARLY_STOP_MIN", 0)
    compiled = exact.fixed_point
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        for case in (kw, dict(kw, previous_set=None)):
            monkeypatch.setattr(exact, "fixed_point", compiled)
            a = predict(idx, st, sets, DRIVERS[drv], engine="numba", **case)
            monkeypatch.setattr(exact, "fixed_point", exact._fixed_point)
            b = predict(idx, st, sets, DRIVERS[drv], engine="numba", **case)
            for f in ("s", "v", "a", "v_max", "t_min"):
                assert np.array_equal(getattr(a, f), getattr(b, f)), (seed, f)


def test_invalid_slots_and_a_general_idm_exponent():
    m = _MAPS["crossing"]
    idx = _INDEX["crossing"]
    rid = m.route_index()
    st = make_state([rid["main"], rid["side"], rid["side"]],
                    [S.s_before(m, "z0", "main", 40.0), S.s_before(m, "z0", "side", 20.0), 5.0], [V, 8.0, 5.0], len(m.routes))
    st = dataclasses.replace(st, valid=np.array([True, True, False]))
    sets = from_pairs([[], [(1, 0)]], 3)
    for drv in (DRIVERS["idm"], Driver(IDM(IDMParams(delta=3.0)), RuleGapAcceptance())):
        a, b = both_engines(idx, st, sets, drv)
        assert_agree(a, b)
        assert np.all(a.v[:, 2] == 0.0)


class _Custom:
    """A driver no engine is registered for: auto and numba refuse it (no silent fallback), numpy runs
    it in the generic loop over the DriverModel protocol."""

    def __init__(self):
        self.inner = Driver(IDM(), RuleGapAcceptance())

    def accel(self, f):
        return self.inner.accel(f)

    def accept_gap(self, g):
        return self.inner.accept_gap(g)


def test_engine_selection():
    c = _MAPS["crossing"]
    veh = [("main", S.s_before(c, "z0", "main", 40.0), V), ("side", S.s_before(c, "z0", "side", 10.0), 2.0)]
    generic = _run(c, veh, {}, _Custom(), "numpy", hdvs_only=True)
    assert generic.t_min is None  # HDVs only: the features loop (IDM + rule through the protocol)
    ref = _run(c, veh, {}, DRIVERS["idm"], "numpy")
    with_cavs = _run(c, veh, {}, _Custom(), "numpy")
    assert with_cavs.t_min is not None and np.array_equal(with_cavs.s, ref.s)  # CAVs: THE step, their controller
    for engine in ("auto", "numba"):
        with pytest.raises(ValueError, match="not supported"):
            _run(c, veh, {}, _Custom(), engine)
    with pytest.raises(ValueError, match="engine"):
        _run(c, veh, {}, DRIVERS["idm"], "cuda")
    deep = Driver(IDM(), MLPGap(MLP.random(4, 1, np.random.default_rng(0), hidden=(8, 8, 8))))
    from coopcli.prediction import rollout_numba

    assert not rollout_numba.supports(deep) and rollout_numba.supports(DRIVERS["mlp"])
    assert np.array_equal(_run(c, veh, {}, DRIVERS["idm"], "auto").s, ref.s)


def _follow_up_only_gap() -> MLPGap:
    """MLP_gap with the follow-up input that accepts exactly when i follows its leader into the zone."""
    w0, b0 = np.zeros((5, 16)), np.zeros(16)
    w0[4, 0], b0[0] = 3.0, -1.5  # h1[0] = tanh(+-1.5) by the flag
    w1, w2 = np.zeros((16, 16)), np.zeros((16, 1))
    w1[0, 0], w2[0, 0] = 3.0, 10.0
    net = MLP((w0, w1, w2), (b0, np.zeros(16), np.zeros(1)), np.zeros(5), np.ones(5))
    return MLPGap(net, GAP_INPUT_SETS["follow-up"])


def test_kernel_feeds_the_follow_up_flag_to_mlp_gap():
    """Both engines give the same trajectories with a gap model that only reads the flag, and the
    flag matters: some scene moves differently from one where no gap is ever accepted."""
    follow = Driver(IDM(), _follow_up_only_gap())
    never = Driver(IDM(), MLPGap(MLP((np.zeros((4, 16)), np.zeros((16, 16)), np.zeros((16, 1))),
                                     (np.zeros(16), np.zeros(16), -np.ones(1)), np.zeros(4), np.ones(4))))
    differs = False
    for name in ("crossing", "roundabout", *(k for k in ("main-road", "t-junction", "roundabout-4") if k in _MAPS)):
        for seed in SEEDS:
            idx, st, sets, kw = _random_case(name, seed)
            a, b = both_engines(idx, st, sets, follow, **kw)
            assert_agree(a, b)
            c = predict(idx, st, sets, never, engine="numpy", **kw)
            differs |= not np.allclose(a.s, c.s)
    assert differs


@pytest.mark.parametrize("seed", range(4))
def test_pair_zone_events_match_their_reference(seed):
    """The compiled pair-zone evaluation (conflict, order, unfulfilled) equals the array expressions,
    with intervals that start before t = 0, never end, touch or nest, and padding zones (-1)."""
    from coopcli.prediction.crossings import pair_zone_events, pair_zone_events_numpy

    rng = np.random.default_rng(seed)
    b_n, n, n_z, kp, n_t1 = 5, 7, 4, 3, 13
    e_idx = rng.integers(0, n_t1 + 1, (b_n, n, n_z))
    x_idx = np.minimum(e_idx + rng.integers(0, 6, (b_n, n, n_z)), n_t1)
    pv = rng.uniform(size=(n, n, kp)) < 0.5
    pz = np.where(pv, rng.integers(0, n_z, (n, n, kp)), -1)
    cand = rng.uniform(size=(b_n, n, n)) < 0.4
    got = pair_zone_events(e_idx, x_idx, pz, pv, cand, n_t1)
    want = pair_zone_events_numpy(e_idx, x_idx, pz, pv, cand, n_t1)
    assert all(g.any() for g in got)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and np.array_equal(g, w)


@pytest.mark.parametrize("seed", range(4))
def test_zone_times_match_their_reference(seed):
    """The compiled scatter of route-zone crossings into zone columns and the crossing ranks equal
    the array expressions (stable argsort of argsorts), with tied and never-reached (inf) entries,
    padding entries and a map without zones."""
    from coopcli.prediction.crossings import zone_times, zone_times_numpy

    rng = np.random.default_rng(seed)
    b_n, n, n_zr, n_t1 = 4, 6, 3, 9
    for n_z in (0, 5):
        zid = np.stack([rng.permutation(max(n_z, 1))[:n_zr] if n_z >= n_zr else np.zeros(n_zr, dtype=np.intp)
                        for _ in range(n)]).astype(np.intp)
        zr_valid = (rng.uniform(size=(n, n_zr)) < 0.7) & (n_z > 0)
        e_in = rng.integers(0, n_t1 + 1, (b_n, n, n_zr))
        e_out = np.minimum(e_in + rng.integers(0, 4, (b_n, n, n_zr)), n_t1)
        # times on a coarse grid (ties) and inf where never reached
        t_in = np.where(e_in < n_t1, rng.integers(0, 4, (b_n, n, n_zr)) * 0.5, np.inf)
        t_out = np.where(e_out < n_t1, t_in + 0.5, np.inf)
        got = zone_times(e_in, t_in, e_out, t_out, zid, zr_valid, n_z, n_t1)
        want = zone_times_numpy(e_in, t_in, e_out, t_out, zid, zr_valid, n_z, n_t1)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape and np.array_equal(g, w)
        if n_z:
            assert np.any(np.isfinite(got[0])) and np.any(got[5] > 0)


@pytest.mark.parametrize("seed", range(4))
def test_hits_by_batch_match_their_reference(seed):
    """The compiled collection of pair hits into (B, N, N) equals the array expressions, with hits
    beyond either vehicle's reach and repeated hits of one pair."""
    from coopcli.geometry.rectangles import hits_by_batch, hits_by_batch_numpy

    rng = np.random.default_rng(seed)
    b_n, n, n_steps = 3, 6, 5
    ia, ib = np.triu_indices(n, k=1)
    n_h = 25
    p = np.sort(rng.integers(0, len(ia), n_h))
    ll = rng.integers(0, b_n * n_steps, n_h)
    s = rng.uniform(0.0, 10.0, (n, b_n * n_steps)).astype(np.float32)  # float32 positions, float64 reach
    s_max = rng.uniform(5.0, 12.0, n)
    s[0, :3] = np.float32(s_max[0])  # at the reach exactly: still counts
    got = hits_by_batch(p, ll, ia, ib, s, s_max, b_n, n)
    want = hits_by_batch_numpy(p, ll, ia, ib, s, s_max, b_n, n)
    assert got.dtype == want.dtype and np.array_equal(got, want) and got.any()
    assert not np.array_equal(got, hits_by_batch(p, ll, ia, ib, s, np.full(n, np.inf), b_n, n))  # the reach matters
    none = hits_by_batch(p[:0], ll[:0], ia, ib, s, s_max, b_n, n)
    assert none.shape == (b_n, n, n) and not none.any()


@pytest.mark.parametrize("seed", range(4))
def test_t_min_of_exits_match_their_reference(seed):
    """The compiled latest-exit t_min per (set, vehicle, zone) equals np.maximum.at over the finite
    exits, with several partners per row target, partners that never leave (inf) and no rows."""
    from coopcli.scene.constraints import t_min_of_exits, t_min_of_exits_numpy

    rng = np.random.default_rng(seed)
    b_n, n, n_z, n_rows = 3, 5, 4, 30
    exit_t = np.where(rng.uniform(size=(b_n, n, n_z)) < 0.3, np.inf, rng.uniform(0.0, 8.0, (b_n, n, n_z)))
    rows = [rng.integers(0, m, n_rows) for m in (b_n, n, n, n_z)]
    got = t_min_of_exits(*rows, exit_t, b_n, n, n_z)
    want = t_min_of_exits_numpy(*rows, exit_t, b_n, n, n_z)
    assert np.array_equal(got, want) and np.isfinite(got).any() and np.isneginf(got).any()
    empty = [r[:0] for r in rows]
    assert np.array_equal(t_min_of_exits(*empty, exit_t, b_n, n, n_z), np.full((b_n, n, n_z), -np.inf))


@pytest.mark.parametrize("name", ["crossing", "roundabout"])
def test_zone_events_match_their_reference(name):
    """The compiled evaluation of a rollout's zones (lines read on the vehicles' routes, crossings,
    ranks, pair-zone events, the collision and unfulfilled flags) equals its array expressions, on
    predicted rollouts with an invalid vehicle and random overlaps."""
    from coopcli.prediction.crossings import zone_events, zone_events_numpy
    from coopcli.prediction.rollout import _zone_lines
    from coopcli.scene.interactions import pair_zones

    seen = np.zeros(4, dtype=bool)  # some entry, exit, collision and all-fulfilled candidate among the cases
    for seed in SEEDS:
        idx, st, sets, kw = _random_case(name, seed)
        pred = predict(idx, st, sets, DRIVERS["idm"], **kw)
        rng = np.random.default_rng(seed)
        x = pred.s.astype(np.float32)
        stop, target = _zone_lines(idx, x.dtype)
        valid = st.valid.copy()
        valid[-1] = False
        overlap = rng.uniform(size=(len(sets), st.n, st.n)) < 0.02
        args = (stop, target, x, (0.5 * st.length).astype(x.dtype), pred.t, idx.rz_zone, idx.rz_valid, pred.route,
                valid, *pair_zones(idx, st, pred.route), sets, overlap, idx.n_zones)
        got, want = zone_events(*args), zone_events_numpy(*args)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape and np.array_equal(g, w)
        seen |= [got[2].any(), got[3].any(), got[9].any(), not got[10].all()]
    assert seen.all()

