"""The report of a results store as `coop report` writes it: `write_report` over the runs, with the
runs of each simulator kept apart, the native-vs-SUMO section, the per-run CSV and the claims lines."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from coopcli.fileio import atomic_write_text
from coopcli.report.report import write_report
from coopcli.report.tables import markdown_table, simulator_of, simulator_safety_table, simulator_table

CSV_COLUMNS = ["map", "scene_kind", "planner", "cav_share", "seed", "status", "wait_time_s", "throughput_per_h",
               "stopped_share", "critical_pet_share", "collisions_cav_cav", "collisions_other", "max_cycle_ms"]
SIMULATOR_SECTION = (
    "\n\n## Native vs SUMO simulator\n\nnone: absolute values; other planners: ratio to none on the same "
    "scenarios of the same simulator [95 % paired bootstrap CI]; 'agree': both CIs on the same side of 1 "
    "(or both containing 1). The tables above count a map's SUMO runs as the scenarios '<map>@sumo'.\n\n")


def write_sweep_report(runs: pd.DataFrame, output: Path, *, source: str, n_boot: int) -> dict[str, Path]:
    """report.md, report.html, figures and tables of `runs` (rows of a results store) in `output`;
    returns name -> path of what was written. Native and SUMO runs of one map are different scenarios
    in the pooled tables ('<map>@sumo'); with both present, table-simulators*.csv and a section of
    report.md put the simulators side by side."""
    runs = runs.assign(simulator=simulator_of(runs))
    several = runs["simulator"].nunique() > 1
    pooled = runs.assign(map=runs["map"] + runs["simulator"].map(lambda s: "" if s == "native" else f"@{s}")) if several else runs
    written = write_report(pooled, output, source=source, n_boot=n_boot)
    if several:
        written.update(write_simulator_section(runs, output, n_boot))
    return written


def write_simulator_section(runs: pd.DataFrame, output: Path, n_boot: int) -> dict[str, Path]:
    """table-simulators.csv, table-simulators-safety.csv and a section appended to report.md: native
    and SUMO side by side."""
    side = simulator_table(runs, n_boot=n_boot)
    safety = simulator_safety_table(runs)
    written = {"table-simulators-safety.csv": output / "table-simulators-safety.csv",
               "table-simulators.csv": output / "table-simulators.csv"}
    atomic_write_text(written["table-simulators-safety.csv"], safety.to_csv(index=False))
    atomic_write_text(written["table-simulators.csv"], side.to_csv(index=False))
    md = output / "report.md"
    text = (md.read_text() if md.is_file() else "") + (
        SIMULATOR_SECTION + markdown_table(side) + "\n\nCollisions (sums) and critical PET (pooled over runs) per "
        "simulator:\n\n" + markdown_table(safety) + "\n")
    atomic_write_text(md, text)
    return written


def write_runs_csv(runs: pd.DataFrame, path: Path) -> None:
    """One row per run: CSV_COLUMNS first, then every other stored column but the raw meta, and the
    simulator that made the run."""
    if "simulator" not in runs.columns:
        runs = runs.assign(simulator=simulator_of(runs))
    cols = [c for c in CSV_COLUMNS if c in runs.columns] + [c for c in runs.columns if c not in CSV_COLUMNS and c != "meta"]
    atomic_write_text(path, runs[cols].to_csv(index=False))


def claims_lines(claims_csv: Path) -> list[str]:
    """The claims check (table-claims.csv) as plain-text lines 'claim | holds? | evidence'."""
    claims = pd.read_csv(claims_csv)
    return ["claim | holds? | evidence"] + [f"{r['claim']} | {r['holds']} | {r['evidence']}" for _, r in claims.iterrows()]
