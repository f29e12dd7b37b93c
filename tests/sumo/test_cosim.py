"""The SUMO co-simulation: a SimRun like the native one, t_min honoured, metrics by the same code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopcli.simulation.sumo.env import INSTALL_HINT, sumo_available

pytestmark = pytest.mark.skipif(not sumo_available(), reason=f"SUMO is not installed: {INSTALL_HINT}")

ROOT = Path(__file__).resolve().parents[2]
MAP = ROOT / "maps/main-road.json"


@pytest.fixture(scope="module")
def scene():
    from coopcli.map.scenario_io import load_scenario

    return load_scenario(MAP)


class _HoldOne:
    """A stub planner: the first CAV that can stop before its first zone gets t_min = T_MIN there."""

    T_MIN = 8.0  # [s]

    def __init__(self):
        self.k = None
        self.line = None
        self.zone = None

    def plan(self, problem):
        from coopcli.planning.problem import Constraints, Plan

        st, idx = problem.state, problem.index
        n = len(st.s)
        if self.k is None:
            for k in np.nonzero(st.is_cav & st.valid)[0]:
                r = st.route[k]
                j = np.nonzero(idx.rz_valid[r])
                if not len(j[0]):
                    continue
                stop = idx.rz_stop[r, j[0][0]]
                if stop - (st.s[k] + 0.5 * st.length[k]) > st.v[k] ** 2 / 4.0 + 10.0:
                    self.k, self.line, self.zone = int(k), float(stop), int(idx.rz_zone[r, j[0][0]])
                    break
        z = np.zeros((n, n), dtype=bool)
        if self.k is None or problem.t > self.T_MIN:
            c = Constraints.empty()
        else:
            i = np.array([self.k])
            c = Constraints(vehicle=i, zone=np.array([self.zone]), partner=i.copy(), s=np.array([self.line]),
                            t_min=np.array([self.T_MIN]), t_max=np.array([np.inf]))
        return Plan(priority=z, constraints=c, nc=z.copy(), order=z.copy(), t=problem.t)


def test_cav_under_t_min_does_not_enter_early(scene, monkeypatch):
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.sumo import cosim

    stub = _HoldOne()
    monkeypatch.setattr(cosim, "make_planner", lambda name, cfg: stub)
    run = cosim.simulate_run_sumo(scene, "stub", 1.0, 3, SimConfig(duration=14.0), map_path=MAP)
    assert stub.k is not None
    assert run.tmin_violations == 0
    first = np.nonzero(run.trip_slot == stub.k)[0][0]
    rows = np.nonzero((run.pass_trip == first) & (run.pass_zone == stub.zone))[0]
    t_enter = run.pass_t_enter[rows[0]]
    assert np.isnan(t_enter) or t_enter >= stub.T_MIN - 1e-6
    # it was held: standing or slow before the line while the constraint was in force
    assert run.v[int(7.0 / 0.1), stub.k] < 3.0


def test_sumo_run_is_a_simrun_and_metrics_are_the_native_code(scene):
    from coopcli.experiments.runner import RunTask, execute_run
    from coopcli.experiments.spec import RunKey
    from coopcli.metrics import run_metrics
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.run import SimRun
    from coopcli.simulation.sumo import simulate_run_sumo

    run = simulate_run_sumo(scene, "fifo", 0.4, 1, SimConfig(duration=12.0), map_path=MAP)
    assert isinstance(run, SimRun) and run.meta["simulator"] == "sumo"
    assert run.s.shape == run.x.shape == (121, 10)
    assert run.meta["sumo"]["max_route_dev_m"] < 1.5
    m = run_metrics(run, scene)
    assert m.trips_exited >= 0 and m.collisions_cav_cav == 0
    from coopcli.simulation import simulate
    from coopcli.simulation.sumo import cosim

    assert cosim.record_collisions is simulate.record_collisions  # collisions: the native recorder
    row = execute_run(RunTask("x", RunKey(str(MAP), "fifo", 0.4, 1), {"duration": 12.0, "simulator": "sumo"}))
    assert row["status"] == "ok", row.get("error")
    assert row["meta"]["run"]["simulator"] == "sumo"
    for k in ("wait_time_s", "throughput_per_h", "stopped_share", "trips_counted", "conflict_pairs"):
        a, b = row[k], getattr(m, k)
        assert (np.isnan(a) and np.isnan(b)) or a == b, k  # same seed, same SUMO run, same metric code


def test_simulator_enters_the_run_id_only_for_sumo():
    from coopcli.experiments.spec import SweepSpec, expand

    native = SweepSpec(maps=(str(MAP),), planners=("none",), cav_shares=(0.0,), seeds=(0,))
    sumo = SweepSpec(maps=(str(MAP),), planners=("none",), cav_shares=(0.0,), seeds=(0,), sim={"simulator": "sumo"})
    assert "simulator" not in native.sim_options()
    assert expand(native)[0][0] != expand(sumo)[0][0]


class _HoldThenUnreachable(_HoldOne):
    """_HoldOne, but while the hold is in force (from T_BAD on) every plan also asks the held CAV to
    clear a line 50 m past its stop line right now: a constraint it cannot meet, so it rejects the plan."""

    T_BAD = 2.0  # [s]

    def plan(self, problem):
        from coopcli.planning.problem import Constraints, Plan

        p = super().plan(problem)
        if self.k is None or not (self.T_BAD <= problem.t <= self.T_MIN):
            return p
        i = np.array([self.k, self.k])
        c = Constraints(vehicle=i, zone=np.array([self.zone] * 2), partner=i.copy(),
                        s=np.array([self.line, self.line + 50.0]), t_min=np.array([self.T_MIN, -np.inf]),
                        t_max=np.array([np.inf, problem.t]))
        return Plan(priority=p.priority, constraints=c, nc=p.nc, order=p.order, t=problem.t)


def test_a_rejected_plan_keeps_the_maneuver_in_force(scene, monkeypatch):
    """As natively (simulate.receive_plan): a CAV rejecting a plan leaves the t_min in force; emptying
    the maneuver (the co-simulation's old rule) released the held CAV before T_MIN."""
    from coopcli.simulation import simulate
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.sumo import cosim

    assert cosim.receive_plan is simulate.receive_plan and cosim.leave_lines is simulate.leave_lines
    stub = _HoldThenUnreachable()
    monkeypatch.setattr(cosim, "make_planner", lambda name, cfg: stub)
    seen = []  # (t [s], t_min (N, Z) [s]) the CAV motion planner acted on at each step
    step = cosim.step

    def spy(tb, vp, consts, w, man, mrow, pf, t, k):
        seen.append((t, man.t_min[0].copy()))
        return step(tb, vp, consts, w, man, mrow, pf, t, k)

    monkeypatch.setattr(cosim, "step", spy)
    run = cosim.simulate_run_sumo(scene, "stub", 1.0, 3, SimConfig(duration=14.0), map_path=MAP)
    assert stub.k is not None and run.n_aborts > 0
    held = [tm[stub.k, stub.zone] for t, tm in seen if 1.0 <= t <= stub.T_MIN]
    assert held and np.all(np.asarray(held) == stub.T_MIN)  # in force from the first plan to T_MIN
    first = np.nonzero(run.trip_slot == stub.k)[0][0]
    rows = np.nonzero((run.pass_trip == first) & (run.pass_zone == stub.zone))[0]
    t_enter = run.pass_t_enter[rows[0]]
    assert np.isnan(t_enter) or t_enter >= stub.T_MIN - 1e-6
    assert run.v[int(7.0 / 0.1), stub.k] < 3.0


def test_short_approaches_reinsert_and_complete_trips_in_sumo():
    """inD bendplatz (routes start ~30 m before their zones and end at the exit border), as the native
    test: reinserted vehicles depart slow enough to stop before the zone, inserted inside the scene
    they have entered it, and every trip of a slot but its last has ended past the exit border."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.scenario_sampling import first_stop
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import scene_index
    from coopcli.simulation.sumo import simulate_run_sumo

    path = ROOT / "maps/real/ind/bendplatz.json"
    m = load_scenario(path)
    stop0 = first_stop(scene_index(m))
    run = simulate_run_sumo(m, "none", 0.0, 0, SimConfig(duration=30.0), map_path=path)
    later = np.nonzero(run.trip_t_start > 0)[0]
    assert len(later) >= 10
    for k in later:
        steps = np.nonzero(run.trip[:, run.trip_slot[k]] == k)[0]
        if not len(steps):
            continue  # SUMO had not inserted it by the end of the run
        step, slot = int(steps[0]), run.trip_slot[k]
        room = stop0[run.trip_route[k]] - (run.s[step, slot] + 0.5 * run.length[slot]) - 5.0
        # SUMO places the vehicle within a step's travel of where coop asked
        assert run.v[step, slot] <= np.sqrt(2 * 2.0 * max(room, 0.0)) + 0.5
        if run.s[step, slot] >= m.routes[run.trip_route[k]].s_entry:
            assert run.trip_entered_scene[k]
    for slot in range(run.trip.shape[1]):
        ks = np.nonzero(run.trip_slot == slot)[0]
        assert np.all(np.isfinite(run.trip_t_end[ks[:-1]]))
