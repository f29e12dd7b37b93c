"""`SimConfig`: every constant of a simulated run in one frozen value (defaults: DESIGN.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

from coopcli.models.protocol import DriverModel
from coopcli.planning.problem import CYCLE_BUDGET, PlannerConfig
from coopcli.scene.cav import CAVParams
from coopcli.scene.world import DEADLOCK_LINE, DEADLOCK_RELEASE, DEADLOCK_WAIT, EXIT_MARGIN, PLANNER_PERIOD
from coopcli.simulation.hdv import HDVParams


@dataclass(frozen=True)
class SimConfig:
    dt: float = 0.1  # [s] simulation step (10 Hz, the rate of the drone datasets after resampling)
    duration: float = 60.0  # [s] per scenario (DESIGN.md)
    n_vehicles: int = 10  # vehicles in the scene at once (DESIGN.md)
    planner_period: float = PLANNER_PERIOD  # [s] planner cycle, 5 Hz (DESIGN.md)
    latency: float = 0.1  # [s] V2X: a plan of time t is received by the CAVs at t + latency
    realtime: bool = False  # True: a cycle slower than `budget` wall-clock keeps the previous maneuver
    budget: float = CYCLE_BUDGET  # [s] wall-clock budget of one cycle (realtime mode)
    reinsert_before: float = 45.0  # [m] reinserted fronts at least this far before the first zone
    reinsert_v_cap: float = 30.0 / 3.6  # [m/s] a reinserted vehicle keeps its speed up to 30 km/h
    exit_margin: float = EXIT_MARGIN  # [m] a vehicle this far past the exit border is reinserted
    reinsert_until: float = float("inf")  # [s] a vehicle leaving later is not replaced (benches: a scene runs out)
    # deadlock breaker (docs/simulation.md): when vehicles stand at their halt lines only because of
    # other standing vehicles they yield to for longer than deadlock_wait, the longest waiter goes
    deadlock_wait: float = DEADLOCK_WAIT  # [s]
    deadlock_line: float = DEADLOCK_LINE  # [m] "at its halt line": front at most this far before it
    deadlock_release: float = DEADLOCK_RELEASE  # [s] the pick ignores standing vehicles until it enters a zone, at most this long
    planner: PlannerConfig = PlannerConfig()
    hdv: HDVParams = HDVParams()
    cav: CAVParams = CAVParams()
    prediction_driver: DriverModel | None = field(default=None, compare=False)  # None: IDM + rule gap
    # diagnostics only (docs/experiments.md, "Why 40 % gains little"): the edge server sees the HDVs'
    # true routes (the paper's planner, and the default, know only their entry)
    hdv_routes_known: bool = False

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.duration > 0 and self.n_vehicles >= 1):
            raise ValueError("SimConfig needs dt > 0, duration > 0, n_vehicles >= 1")
        ratio = self.planner_period / self.dt
        if self.planner_period <= 0 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"planner_period ({self.planner_period} s) must be a positive multiple of dt ({self.dt} s)")
        if self.latency < 0 or self.budget <= 0:
            raise ValueError("latency must be >= 0 and budget > 0")
        if self.deadlock_wait <= 0 or self.deadlock_line < 0 or self.deadlock_release <= 0:
            raise ValueError("deadlock_wait and deadlock_release must be > 0, deadlock_line >= 0")
        if self.reinsert_before < 0 or self.reinsert_v_cap < 0 or self.exit_margin < 0:
            raise ValueError("reinsert_before, reinsert_v_cap and exit_margin must be >= 0")
