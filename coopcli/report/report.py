"""The sweep report: Markdown and HTML with the paper's tables, ours beside the paper's numbers, and figures.

`write_report(runs, out_dir)` writes report.md, report.html, metrics-<kind>.png, and the tables as CSV
(table-comparison.csv: the long form with CIs; table-runtime.csv). Paper numbers are from DESIGN.md
(Mertens & Buchholz, all scenarios pooled): they apply to the pooled table at 40 % and 100 % CAVs.

`write_store_report(runs, out_dir)` is the report of a whole results store (`coop report`): runs of
different settings (`experiments.settings`) are never pooled. A store of one setting gets one report in
`out_dir`; a store of several gets one report per setting in `out_dir/settings-<k>/` (k in the order the
settings were first run) and an index report.md / report.html in `out_dir` naming each setting. Within
a setting, native and SUMO runs are pooled as different scenarios and also set side by side.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.experiments.settings import describe_settings, settings_of_meta
from coopcli.experiments.store import LEGACY_METRICS_VERSION
from coopcli.fileio import atomic_write_text
from coopcli.report.sweep_plots import render_sweep_plots
from coopcli.report.tables import (
    BASE,
    KIND_METRICS,
    METRICS,
    N_BOOT,
    PAPER_SHARES,
    claims_table,
    comparison_table,
    markdown_table,
    ok_runs,
    runtime_table,
    simulator_of,
    simulator_safety_table,
    simulator_table,
    wide_table,
)
from coopcli.text import plural

# The paper's results (DESIGN.md): base values of `none`, ratios of the others to `none`.
PAPER = {
    0.4: {
        "none": {"wait_time_s": 4.58, "throughput_per_h": 1180.0, "stopped_share": 0.264},
        "nc": {"wait_time_s": 0.93, "throughput_per_h": 1.01},
        "fifo": {"wait_time_s": 0.89, "throughput_per_h": 1.02},
        "heur": {"wait_time_s": 0.88, "throughput_per_h": 1.03},
        "opt": {"wait_time_s": 0.87, "throughput_per_h": 1.03},
    },
    1.0: {
        "none": {"wait_time_s": 5.12, "throughput_per_h": 1166.0, "stopped_share": 0.297},
        "nc": {"wait_time_s": 0.77, "throughput_per_h": 1.07, "stopped_share": 0.81},
        "fifo": {"wait_time_s": 0.47, "throughput_per_h": 1.18, "stopped_share": 0.66},
        "heur": {"wait_time_s": 0.42, "throughput_per_h": 1.18, "stopped_share": 0.79},
        "opt": {"wait_time_s": 0.35, "throughput_per_h": 1.19, "stopped_share": 0.86},
    },
}
PAPER_NOTES = (
    "Critical PET < 1 s: 0.0–0.4 % of conflicting pairs for every planner and share.",
    "Planner time: OPT overran 200 ms in 13.3 % of scenarios; the other planners stayed below 50 ms.",
    "Collisions between CAVs: 0.",
    "Paper scale: 316 scenarios (4 main-road intersections, 1 right-before-left, 7 roundabouts, 1 narrowing) x 11 CAV shares, 60 s each.",
)


def paper_cell(share: float, planner: str, metric: str, unit: str) -> str:
    v = PAPER.get(round(share, 6), {}).get(planner, {}).get(metric)
    if metric == "critical_pet_share" and planner == BASE and round(share, 6) in PAPER:
        return "0.0–0.4 %"  # the paper gives a range for every planner and share
    if v is None:
        return "–"
    if planner == BASE:
        return f"{v * 100:.1f} %" if unit == "%" else f"{v:.2f} s" if unit == "s" else f"{v:.0f} {unit}"
    return f"{v:.2f}"


def side_by_side_table(long: pd.DataFrame, share: float) -> pd.DataFrame:
    """Ours beside the paper's at one CAV share: per metric an 'ours' and a 'paper' column (none:
    absolute values, the others: ratios to none; ours with the paired bootstrap 95 % CI)."""
    ours = wide_table(long, share)
    planners = list(dict.fromkeys(list(ours["planner"]) + list(PAPER.get(round(share, 6), {}))))
    rows = []
    for p in planners:
        mine = ours[ours["planner"] == p]
        row = {"planner": p}
        for m in METRICS:
            row[f"{m.label}: ours"] = mine.iloc[0][m.label] if len(mine) else "–"
            if m.paper:
                row[f"{m.label}: paper"] = paper_cell(share, p, m.column, m.unit)
        row["scenarios"] = int(mine.iloc[0]["scenarios"]) if len(mine) else 0
        rows.append(row)
    return pd.DataFrame(rows)


def paper_table(share: float) -> pd.DataFrame | None:
    if round(share, 6) not in PAPER:
        return None
    rows = []
    for p in PAPER[round(share, 6)]:
        row = {"planner": p}
        for m in METRICS:
            if m.paper:
                row[m.label] = paper_cell(share, p, m.column, m.unit)
        rows.append(row)
    return pd.DataFrame(rows)


def write_report(runs: pd.DataFrame, out_dir: Path, *, title: str = "coop sweep report", source: str = "",
                 n_boot: int = 2000) -> dict[str, Path]:
    """Write the report into `out_dir`; returns name -> path of what was written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ok = ok_runs(runs)
    n_err = int((runs["status"] != "ok").sum()) if "status" in runs else 0
    shares = sorted(set(ok["cav_share"].unique()))
    metrics = METRICS + KIND_METRICS
    long = comparison_table(ok, n_boot=n_boot, metrics=metrics) if len(ok) else comparison_table(runs.iloc[:0], metrics=metrics)
    rt = runtime_table(ok) if len(ok) else pd.DataFrame()
    claims = claims_table(ok, n_boot=n_boot)
    figures = render_sweep_plots(ok, out_dir) if len(ok) else {}
    written: dict[str, Path] = {f"figure:{k}": p for k, p in figures.items()}
    for name, frame in (("table-comparison.csv", long), ("table-runtime.csv", rt), ("table-claims.csv", claims)):
        atomic_write_text(out_dir / name, frame.to_csv(index=False))
        written[name] = out_dir / name

    sections = _sections(ok, long, rt, claims, shares, figures, n_err, _older_metrics(ok))
    header = (f"{plural(len(runs), 'run')} ({len(ok)} ok, {n_err} failed), {plural(ok['map'].nunique() if len(ok) else 0, 'map')}, "
              f"{plural(ok['seed'].nunique() if len(ok) else 0, 'seed')}, planners {', '.join(sorted(ok['planner'].unique())) if len(ok) else '–'}, "
              f"CAV shares {', '.join(f'{s:g}' for s in shares) or '–'}")
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    md = [f"# {title}", "", f"{header}.  " + (f"Source: `{source}`.  " if source else "") + f"Written {stamp}.", ""]
    hb = [f"<h1>{html.escape(title)}</h1>", f"<p>{html.escape(header)}. {html.escape(f'Source: {source}. ' if source else '')}Written {stamp}.</p>"]
    for heading, text, frames, image in sections:
        md += [f"## {heading}", "", text, ""]
        hb += [f"<h2>{html.escape(heading)}</h2>", f"<p>{html.escape(text)}</p>"]
        for caption, frame in frames:
            md += [f"**{caption}**", "", markdown_table(frame), ""]
            hb += [f"<h4>{html.escape(caption)}</h4>", frame.to_html(index=False, na_rep="–", border=0, classes="t")]
        if image is not None:
            md += [f"![{heading}]({image.name})", ""]
            hb += [f'<img src="{html.escape(image.name)}" alt="{html.escape(heading)}" width="900">']
    atomic_write_text(out_dir / "report.md", "\n".join(md) + "\n")
    style = ("body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
             "table.t{border-collapse:collapse;margin:.5em 0 1.5em}table.t td,table.t th{padding:3px 10px;"
             "border-bottom:1px solid #ddd;text-align:right}table.t td:first-child{text-align:left}")
    page = (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(hb) + "\n</body></html>\n")
    atomic_write_text(out_dir / "report.html", page)
    written["report.md"] = out_dir / "report.md"
    written["report.html"] = out_dir / "report.html"
    return written


def _older_metrics(ok: pd.DataFrame) -> int:
    """Runs stored before the censored-trip metrics (`experiments.store`): no default waiting figures."""
    return int((ok["metrics_version"] == LEGACY_METRICS_VERSION).sum()) if "metrics_version" in ok else 0


def _sections(ok, long, rt, claims, shares, figures, n_err, n_older):
    out = [("Claims check", "The paper's claims. Each interval is a paired bootstrap 95 % CI over "
            "scenarios (map + seed); 'yes' when every interval lies on the claimed side, 'no' when one lies wholly "
            "on the other side, 'inconclusive' otherwise.",
            [("claim | holds? | evidence", claims.rename(columns={"holds": "holds?"}))], None)]
    explain = ("`none`: absolute values (mean over scenarios, bootstrap 95 % CI). Other planners: ratio of their "
               "mean to `none`'s over the same scenarios (map + seed), paired bootstrap 95 % CI. Waiting time and "
               "stopped vehicles count every trip that entered the scene, a trip still inside at the end with its "
               "waiting so far (the paper's definition); 'completed trips' beside them counts only trips that also "
               "left the scene inside the run.")
    main = [s for s in shares if any(np.isclose(s, p) for p in PAPER_SHARES)]
    for s in main:
        frames = [(f"{s * 100:.0f} % CAVs: ours (pooled over our scenarios) beside the paper's (316 scenarios pooled)",
                   side_by_side_table(long, s))]
        out.append((f"Main table: {s * 100:.0f} % CAVs", explain, frames, None))
    if main:
        out.append(("Waiting and stops by vehicle kind", "The waiting and stop figures of CAV trips and of HDV "
                    "trips apart (`none`: values; others: ratios to `none`'s figure of the same kind, paired "
                    "bootstrap 95 % CI); '–' where the share has no trip of that kind.",
                    [(f"{s * 100:.0f} % CAVs", wide_table(long, s, KIND_METRICS)) for s in main], None))
    others = [s for s in shares if s not in main]
    if others:
        out.append(("Every other CAV share", explain,
                    [(f"{s * 100:.0f} % CAVs", wide_table(long, s)) for s in others], None))
    if len(rt):
        show = rt.assign(share_over_200ms=(rt["share_over_200ms"] * 100).round(1).astype(str) + " %")
        text = ("max_cycle_ms: the longest planner cycle of any run; mean_max_cycle_ms: the mean over runs of each "
                "run's longest cycle; p50_cycle_ms / p99_cycle_ms: the median over runs of each run's median / 99th "
                "percentile cycle, max_p99_cycle_ms the largest run p99; share_over_200ms: runs with any cycle "
                "over the 200 ms budget. Paper: "
                + " ".join(PAPER_NOTES[1:3]))
        out.append(("Planner run time and collisions", text, [("per planner", show)], None))
    for kind, path in figures.items():
        out.append((f"Scene kind: {kind.replace('_', ' ')}", "Each metric against the CAV share; mean over "
                    "scenarios with 95 % bootstrap band.", [], path))
    notes = " ".join(PAPER_NOTES[:1] + PAPER_NOTES[3:]) + (f" {plural(n_err, 'run')} failed and {'is' if n_err == 1 else 'are'} left out." if n_err else "")
    if n_older:
        notes += (f" {plural(n_older, 'run')} {'was' if n_older == 1 else 'were'} stored by an older coop that counted "
                  f"completed trips only: {'its' if n_older == 1 else 'their'} default waiting and stop figures are "
                  "missing ('–'); `coop simulate` on the same store reruns them.")
    out.append(("Notes", notes, [], None))
    return out


# ----------------------------------------------------------------------------- a whole results store

SETTINGS_FOLDER = "settings-{k}"  # subfolder of the k-th setting (1-based) when a store holds several


@dataclass(frozen=True)
class SettingsReport:
    """The report of one setting of a store: where it is, what sets it apart, its runs and claims."""

    folder: Path  # holds its report.md
    label: str  # the options in which it differs from the store's other settings ('same settings' alone)
    runs: int
    ok: int
    claims: pd.DataFrame  # claim, holds, evidence


def settings_column(runs: pd.DataFrame) -> pd.Series:
    """Per run its settings key (`experiments.settings.settings_key`), from the stored meta."""
    if "meta" not in runs:
        return pd.Series(settings_of_meta(None), index=runs.index)
    return runs["meta"].map(settings_of_meta)


def write_store_report(runs: pd.DataFrame, out_dir: Path, *, source: str = "", n_boot: int = N_BOOT,
                       title: str = "coop sweep report") -> list[SettingsReport]:
    """The report of a store's runs (`ResultsStore.to_frame`): one per setting, never pooled (see the
    module docstring); returns one `SettingsReport` per setting, in folder order."""
    out_dir = Path(out_dir)
    settings = settings_column(runs)
    first = runs.assign(_s=settings).groupby("_s")["created"].min() if "created" in runs else None
    keys = sorted(settings.unique(), key=lambda k: ("" if first is None else str(first[k]), k))
    labels = describe_settings(keys)
    if len(keys) == 1:
        return [_settings_report(runs, out_dir, labels[keys[0]], source, n_boot, title)]
    reports = [_settings_report(runs[settings == k], out_dir / SETTINGS_FOLDER.format(k=i), labels[k], source, n_boot,
                                f"{title}: {labels[k]}") for i, k in enumerate(keys, 1)]
    _write_settings_index(reports, out_dir, source, title)
    return reports


def _settings_report(runs: pd.DataFrame, out_dir: Path, label: str, source: str, n_boot: int, title: str) -> SettingsReport:
    """`write_report` of one setting; native and SUMO runs of a scenario count as two scenarios
    ('<map>@sumo') in its tables, and a section sets the simulators side by side."""
    sims = simulator_of(runs)
    several = sims.nunique() > 1
    pooled = runs.assign(map=runs["map"] + sims.map(lambda s: "" if s == "native" else f"@{s}")) if several else runs
    written = write_report(pooled, out_dir, title=title, source=source, n_boot=n_boot)
    if several:
        _write_simulator_section(runs, out_dir, n_boot)
    claims = pd.read_csv(written["table-claims.csv"])
    return SettingsReport(out_dir, label, len(runs), int((runs["status"] == "ok").sum()), claims)


def _write_simulator_section(runs: pd.DataFrame, out_dir: Path, n_boot: int) -> None:
    """table-simulators.csv, table-simulators-safety.csv and a section of report.md: native and SUMO side by side."""
    side = simulator_table(runs, n_boot=n_boot)
    safety = simulator_safety_table(runs)
    atomic_write_text(out_dir / "table-simulators-safety.csv", safety.to_csv(index=False))
    atomic_write_text(out_dir / "table-simulators.csv", side.to_csv(index=False))
    md = out_dir / "report.md"
    text = md.read_text(encoding="utf-8") + (
        "\n\n## Native vs SUMO simulator\n\nnone: absolute values; other planners: ratio to none on the same "
        "scenarios of the same simulator [95 % paired bootstrap CI]; 'agree': both CIs on the same side of 1 "
        "(or both containing 1). The tables above count a map's SUMO runs as the scenarios '<map>@sumo'.\n\n"
        + markdown_table(side) + "\n\nCollisions (sums) and critical PET (pooled over runs) per simulator:\n\n"
        + markdown_table(safety) + "\n")
    atomic_write_text(md, text)


def _write_settings_index(reports: list[SettingsReport], out_dir: Path, source: str, title: str) -> None:
    """report.md and report.html of a store of several settings: one row (and link) per setting."""
    table = pd.DataFrame([{"report": f"{r.folder.name}/report.md", "settings": r.label, "runs": r.runs, "ok": r.ok}
                          for r in reports])
    text = (f"{source or 'The store'} holds runs of {len(reports)} different settings. Runs of different settings are "
            "never pooled: each setting has its own report (tables, claims check, figures) in its folder. The "
            "settings column names only the options in which they differ ('default': the simulator's default).")
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    md = [f"# {title}", "", text, "", markdown_table(table), "", f"Written {stamp}.", ""]
    atomic_write_text(out_dir / "report.md", "\n".join(md))
    links = table.assign(report=[f'<a href="{html.escape(r.folder.name)}/report.html">{html.escape(r.folder.name)}</a>'
                                 for r in reports], settings=[html.escape(r.label) for r in reports])
    page = (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title></head><body>\n"
            f"<h1>{html.escape(title)}</h1>\n<p>{html.escape(text)}</p>\n"
            + links.to_html(index=False, escape=False, border=0) + f"\n<p>Written {stamp}.</p>\n</body></html>\n")
    atomic_write_text(out_dir / "report.html", page)
