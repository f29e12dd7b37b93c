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
    for k in ("wait_time_s", "throughput_per_h", "stopped_share", "trips_measured", "conflict_pairs"):
        a, b = row[k], getattr(m, k)
        assert (np.isnan(a) and np.isnan(b)) or a == b, k  # same seed, same SUMO run, same metric code


def test_simulator_enters_the_run_id_only_for_sumo():
    from coopcli.experiments.spec import SweepSpec, expand

    native = SweepSpec(maps=(str(MAP),), planners=("none",), cav_shares=(0.0,), seeds=(0,))
    sumo = SweepSpec(maps=(str(MAP),), planners=("none",), cav_shares=(0.0,), seeds=(0,), sim={"simulator": "sumo"})
    assert "simulator" not in native.sim_options()
    assert expand(native)[0][0] != expand(sumo)[0][0]
