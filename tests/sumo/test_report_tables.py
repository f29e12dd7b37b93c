"""coop report's native-vs-SUMO tables on a small store-like frame (no SUMO needed)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd


def _runs() -> pd.DataFrame:
    rows = []
    for sim in ("native", "sumo"):
        for planner in ("none", "fifo"):
            for seed in range(3):
                meta = {"run": {"simulator": sim}} if sim == "sumo" else {"run": {}}
                rows.append({"run_id": f"{sim}{planner}{seed}", "map": "m", "planner": planner, "cav_share": 1.0,
                             "seed": seed, "status": "ok", "wait_time_s": 10.0 if planner == "none" else 5.0 + seed,
                             "throughput_per_h": 600.0, "stopped_share": 0.5, "critical_pet_share": 0.0,
                             "collisions_cav_cav": int(sim == "sumo" and seed == 0), "collisions_cav_hdv": 0,
                             "collisions_hdv_hdv": 0, "critical_pairs": 1 if sim == "sumo" else 0,
                             "conflict_pairs": 10, "meta": json.dumps(meta)})
    return pd.DataFrame(rows)


def test_safety_table_counts_collisions_and_pools_pet_per_simulator():
    from coopcli.report.tables import simulator_safety_table

    t = simulator_safety_table(_runs()).set_index("simulator")
    assert t.loc["native", "runs"] == t.loc["sumo", "runs"] == 6
    assert t.loc["native", "collisions_cav_cav"] == 0 and t.loc["sumo", "collisions_cav_cav"] == 2
    assert np.isclose(t.loc["sumo", "critical_pet_share"], 6 / 60) and t.loc["native", "critical_pet_share"] == 0
