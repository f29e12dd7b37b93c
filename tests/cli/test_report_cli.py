"""`coop report` of a store holding native and SUMO runs: the pooled tables count a map's SUMO runs as
their own scenarios, the native-vs-SUMO section and tables are written (coopcli.report.sweep_report),
and the CSV names each run's simulator."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from coopcli.cli.main import main
from coopcli.experiments import ResultsStore, SweepSpec, run_sweep
from coopcli.report.sweep_report import CSV_COLUMNS
from tests.experiments.fake_runs import fake_run

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def mixed_store(tmp_path) -> Path:
    store = tmp_path / "r.sqlite"
    spec = SweepSpec(maps=(str(REPO / "maps" / "t-junction.json"),), planners=("none", "fifo"), cav_shares=(0.0, 1.0),
                     seeds=(0, 1, 2), duration=10.0)
    run_sweep(spec, store, jobs=1, run_fn=fake_run, progress=False)
    with ResultsStore(store) as s:
        rows = s.to_frame()
        for row in rows.to_dict(orient="records"):  # the same scenarios again, as SUMO runs
            meta = json.loads(row["meta"]) if isinstance(row["meta"], str) else {}
            meta.setdefault("run", {})["simulator"] = "sumo"
            keep = {k: v for k, v in row.items() if k != "created" and not (isinstance(v, float) and v != v)}
            s.record({**keep, "run_id": row["run_id"] + "-sumo", "meta": meta})
    return store


def test_report_keeps_simulators_apart(mixed_store, tmp_path, capsys) -> None:
    rep, csv = tmp_path / "rep", tmp_path / "runs.csv"
    with pytest.raises(SystemExit) as done:
        main(["report", str(mixed_store), "-o", str(rep), "--csv", str(csv), "--n-boot", "50"])
    out = capsys.readouterr()
    assert done.value.code == 0, out.err
    assert out.out.splitlines()[0] == "claim | holds? | evidence"
    assert out.out.splitlines()[-1] == f"{rep / 'report.md'}: 24 runs (24 ok); {csv}"
    md = (rep / "report.md").read_text()
    assert "## Native vs SUMO simulator" in md
    side = pd.read_csv(rep / "table-simulators.csv")
    assert len(side) > 0
    safety = pd.read_csv(rep / "table-simulators-safety.csv")
    assert set(safety["simulator"]) == {"native", "sumo"}
    comparison = pd.read_csv(rep / "table-comparison.csv")
    assert set(comparison["n_scenarios"]) == {6}  # t-junction and t-junction@sumo, 3 seeds each
    runs = pd.read_csv(csv)
    assert list(runs.columns[: len(CSV_COLUMNS)]) == CSV_COLUMNS
    assert runs["simulator"].value_counts().to_dict() == {"native": 12, "sumo": 12}
