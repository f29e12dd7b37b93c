"""Metrics of one simulated run (`run_metrics`): waiting, throughput, stops, PET, collisions, planner time."""

from coopcli.metrics.run_metrics import (
    CRITICAL_PET,
    CYCLE_BUDGET_MS,
    METRICS_VERSION,
    STOP_SPEED,
    WAIT_SPEED,
    WALL_CLOCK_FIELDS,
    RunMetrics,
    TripWaits,
    run_metrics,
    trip_waits,
)

__all__ = ["CRITICAL_PET", "CYCLE_BUDGET_MS", "METRICS_VERSION", "STOP_SPEED", "WAIT_SPEED", "WALL_CLOCK_FIELDS", "RunMetrics", "TripWaits",
           "run_metrics", "trip_waits"]
