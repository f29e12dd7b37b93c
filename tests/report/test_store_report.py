"""`write_store_report`: one report per settings (never pooled), native and SUMO side by side within one."""

from __future__ import annotations

import json

import pandas as pd

from coopcli.report.report import write_store_report


def _runs(settings: list[dict], simulators=("native",)) -> pd.DataFrame:
    """none waits 10 s, fifo 5 s + seed; each settings' runs carry its sim_options (and a later stamp)."""
    rows = []
    for k, opts in enumerate(settings):
        for sim in simulators:
            for planner in ("none", "fifo"):
                for seed in range(3):
                    sim_options = {**opts, **({"simulator": sim} if sim != "native" else {})}
                    rows.append({"run_id": f"{k}{sim}{planner}{seed}", "map": "m", "scene_kind": "main_road",
                                 "planner": planner, "cav_share": 1.0, "seed": seed, "status": "ok",
                                 "wait_time_s": (10.0 if planner == "none" else 5.0 + seed) * (k + 1),
                                 "throughput_per_h": 600.0, "stopped_share": 0.5, "critical_pet_share": 0.0,
                                 "collisions_cav_cav": 0, "collisions_cav_hdv": 0, "collisions_hdv_hdv": 0,
                                 "collisions_other": 0, "critical_pairs": 0, "conflict_pairs": 10,
                                 "max_cycle_ms": 1.0, "any_cycle_over_budget": False,
                                 "created": f"2026-01-0{9 - k}T00:00:00+00:00",  # the later settings first
                                 "meta": json.dumps({"sim_options": sim_options, "run": {"simulator": sim}})})
    return pd.DataFrame(rows)


def test_one_setting_one_report_with_the_simulators_side_by_side(tmp_path):
    reports = write_store_report(_runs([{"duration": 5.0}], ("native", "sumo")), tmp_path, n_boot=50)
    assert [(r.folder, r.label, r.runs, r.ok) for r in reports] == [(tmp_path, "same settings", 12, 12)]
    md = (tmp_path / "report.md").read_text()
    assert "## Native vs SUMO simulator" in md and (tmp_path / "table-simulators.csv").is_file()
    assert not list(tmp_path.glob("settings-*"))


def test_several_settings_are_reported_apart_in_the_order_first_run(tmp_path):
    runs = _runs([{"duration": 5.0}, {"duration": 30.0, "planner": {"switching_cost": 0.0}}])
    reports = write_store_report(runs, tmp_path, n_boot=50, source="r.sqlite")
    # settings 1 was stamped later: the 30 s runs come first
    assert [(r.folder.name, r.label, r.runs) for r in reports] == [
        ("settings-1", "duration=30, planner.switching_cost=0", 6), ("settings-2", "duration=5, planner.switching_cost=default", 6)]
    for r, factor in zip(reports, (2, 1)):
        long = pd.read_csv(r.folder / "table-comparison.csv")
        none = long[(long.planner == "none") & (long.metric == "wait_time_s")].iloc[0]
        assert none.estimate == 10.0 * factor and none.n_scenarios == 3  # its own runs only, not a mean of both
    index = (tmp_path / "report.md").read_text()
    assert "r.sqlite holds runs of 2 different settings" in index
    assert "| settings-1/report.md | duration=30, planner.switching_cost=0 | 6 | 6 |" in index
    html = (tmp_path / "report.html").read_text()
    assert '<a href="settings-2/report.html">settings-2</a>' in html
