"""The paper's tables from a sweep's runs (one row per run, as `ResultsStore.to_frame` gives).

For each CAV share: the base planner (`none`) in absolute values, every other planner as the ratio
of its mean to the base's mean over the same scenarios, with a paired bootstrap 95 % confidence
interval. A scenario is one (map, seed) pair: at one CAV share every planner runs the same
scenario, so resampling scenarios (not runs) keeps the pairs together. Plus the planners' run time:
the largest cycle time of any run and the share of runs with any cycle over 200 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from coopcli.text import plural

BASE = "none"
PAPER_SHARES = (0.4, 1.0)  # CAV shares the paper tabulates
N_BOOT = 2000  # bootstrap resamples
LEVEL = 0.95  # confidence level


@dataclass(frozen=True)
class Metric:
    column: str
    label: str
    unit: str  # "%" for shares (shown x100)
    paper: bool = True  # the paper reports this figure (a completed-trip figure stands beside it, without)


WAIT = Metric("wait_time_s", "waiting time", "s")
WAIT_COMPLETED = Metric("wait_time_completed_s", "waiting time, completed trips", "s", paper=False)
THROUGHPUT = Metric("throughput_per_h", "throughput", "veh/h")
STOPPED = Metric("stopped_share", "stopped vehicles", "%")
STOPPED_COMPLETED = Metric("stopped_share_completed", "stopped vehicles, completed trips", "%", paper=False)
CRITICAL_PET = Metric("critical_pet_share", "critical PET < 1 s", "%")
# the tables: each default figure (every trip that entered the scene, right-censored at the end) with the
# completed-trip figure beside it (coopcli/metrics/run_metrics.py)
METRICS = (WAIT, WAIT_COMPLETED, THROUGHPUT, STOPPED, STOPPED_COMPLETED, CRITICAL_PET)
FIGURE_METRICS = (WAIT, THROUGHPUT, STOPPED, CRITICAL_PET)  # the 2 x 2 panels of a scene kind
# per vehicle kind (the trip's kind): each figure of CAV trips and of HDV trips
KIND_METRICS = tuple(
    Metric(f"{base}_{kind}{suffix}", f"{label}, {kind.upper()}", unit, paper=False)
    for base, suffix, label, unit in (("wait_time", "_s", "waiting time", "s"),
                                      ("wait_time_completed", "_s", "waiting time, completed trips", "s"),
                                      ("stopped_share", "", "stopped vehicles", "%"),
                                      ("stopped_share_completed", "", "stopped vehicles, completed trips", "%"))
    for kind in ("cav", "hdv"))
SCENARIO = ["map", "seed"]
# why a metric is NaN in a run (RunMetrics): what a table or figure without a value says
NO_VALUE = {
    "wait_time_s": "no trip entered the scene",
    "stopped_share": "no trip entered the scene",
    "wait_time_completed_s": "no trip passed the scene",
    "stopped_share_completed": "no trip passed the scene",
    "throughput_per_h": "no run window",
    "critical_pet_share": "no conflicting passages",
    **{m.column: f"no {'CAV' if '_cav' in m.column else 'HDV'} trip {'passed' if 'completed' in m.column else 'entered'} the scene"
       for m in KIND_METRICS},
}


def bootstrap_ratio(base: np.ndarray, other: np.ndarray, *, n_boot: int = N_BOOT, level: float = LEVEL,
                    rng: np.random.Generator | None = None) -> tuple[float, float, float]:
    """mean(other) / mean(base) over S paired scenarios, and its paired bootstrap percentile CI.

    Each resample draws S scenario indices with replacement and uses them for both arrays.
    NaN when there is no pair or the base mean is 0; the CI is NaN with a single pair.
    """
    base, other = np.asarray(base, float), np.asarray(other, float)
    if base.shape != other.shape:
        raise ValueError("paired arrays need one shape")
    n = len(base)
    if n == 0 or base.mean() == 0:
        return float("nan"), float("nan"), float("nan")
    ratio = float(other.mean() / base.mean())
    if n < 2:
        return ratio, float("nan"), float("nan")
    rng = rng or np.random.default_rng(0)
    # idx[b, s]: scenario drawn at position s of resample b
    idx = rng.integers(0, n, size=(n_boot, n))
    bm = base[idx].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = other[idx].mean(axis=1) / bm
    r = r[np.isfinite(r)]
    if not len(r):
        return ratio, float("nan"), float("nan")
    lo, hi = np.quantile(r, [(1 - level) / 2, (1 + level) / 2])
    return ratio, float(lo), float(hi)


def bootstrap_mean(x: np.ndarray, *, n_boot: int = N_BOOT, level: float = LEVEL,
                   rng: np.random.Generator | None = None) -> tuple[float, float, float]:
    """Mean of x over scenarios and its bootstrap percentile CI (NaN CI with fewer than 2 values)."""
    x = np.asarray(x, float)
    if not len(x):
        return float("nan"), float("nan"), float("nan")
    if len(x) < 2:
        return float(x.mean()), float("nan"), float("nan")
    rng = rng or np.random.default_rng(0)
    m = x[rng.integers(0, len(x), size=(n_boot, len(x)))].mean(axis=1)
    lo, hi = np.quantile(m, [(1 - level) / 2, (1 + level) / 2])
    return float(x.mean()), float(lo), float(hi)


def ok_runs(runs: pd.DataFrame) -> pd.DataFrame:
    return runs[runs["status"] == "ok"] if "status" in runs else runs


def comparison_table(runs: pd.DataFrame, *, base: str = BASE, cav_shares: tuple[float, ...] | None = None,
                     metrics: tuple[Metric, ...] = METRICS, n_boot: int = N_BOOT, seed: int = 0) -> pd.DataFrame:
    """Long table: one row per (cav_share, planner, metric).

    Columns: cav_share, planner, metric, kind ('value' for the base, 'ratio' for the others), estimate,
    ci_low, ci_high, n_scenarios, mean (the planner's own mean over those scenarios), base_mean.
    cav_shares: the shares to tabulate (default: every share present).
    """
    df = ok_runs(runs)
    rng = np.random.default_rng(seed)
    shares = sorted(df["cav_share"].unique()) if cav_shares is None else list(cav_shares)
    planners = planner_order(df["planner"].unique(), base)
    rows = []
    for share in shares:
        at = df[np.isclose(df["cav_share"], share)]
        for m in metrics:
            if m.column not in at:  # a frame without that figure (hand-made, or of an older store)
                continue
            # wide[scenario, planner]: the metric of that planner on that scenario
            wide = at.pivot_table(index=SCENARIO, columns="planner", values=m.column, aggfunc="mean")
            for p in planners:
                if p not in wide:
                    continue
                if p == base:
                    x = wide[p].dropna().to_numpy()
                    est, lo, hi = bootstrap_mean(x, n_boot=n_boot, rng=rng)
                    rows.append(_row(share, p, m, "value", est, lo, hi, len(x), est, est))
                elif base in wide:
                    pair = wide[[base, p]].dropna()
                    b, o = pair[base].to_numpy(), pair[p].to_numpy()
                    est, lo, hi = bootstrap_ratio(b, o, n_boot=n_boot, rng=rng)
                    rows.append(_row(share, p, m, "ratio", est, lo, hi, len(pair),
                                     float(o.mean()) if len(o) else np.nan, float(b.mean()) if len(b) else np.nan))
    cols = ["cav_share", "planner", "metric", "kind", "estimate", "ci_low", "ci_high", "n_scenarios", "mean", "base_mean"]
    return pd.DataFrame(rows, columns=cols)


def _row(share, planner, m, kind, est, lo, hi, n, mean, base_mean) -> dict:
    return {"cav_share": float(share), "planner": planner, "metric": m.column, "kind": kind, "estimate": est,
            "ci_low": lo, "ci_high": hi, "n_scenarios": int(n), "mean": mean, "base_mean": base_mean}


def runtime_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per planner: runs, max cycle time [ms] of any run, mean of the per-run max, the median over runs
    of each run's median cycle and of its 99th percentile, the largest run p99, share of runs with any
    cycle over 200 ms, collisions between CAVs and others (sums)."""
    df = ok_runs(runs)
    rows = []
    for p in planner_order(df["planner"].unique()):
        g = df[df["planner"] == p]
        over = g["any_cycle_over_budget"].astype(float) if "any_cycle_over_budget" in g else pd.Series(dtype=float)
        rows.append({
            "planner": p,
            "runs": len(g),
            "max_cycle_ms": float(g["max_cycle_ms"].max()) if len(g) else np.nan,
            "mean_max_cycle_ms": float(g["max_cycle_ms"].mean()) if len(g) else np.nan,
            "p50_cycle_ms": _median(g, "p50_cycle_ms"),
            "p99_cycle_ms": _median(g, "p99_cycle_ms"),
            "max_p99_cycle_ms": float(g["p99_cycle_ms"].max()) if "p99_cycle_ms" in g and g["p99_cycle_ms"].notna().any() else np.nan,
            "share_over_200ms": float(over.mean()) if len(over) else np.nan,
            "collisions_cav_cav": int(g["collisions_cav_cav"].sum()),
            "collisions_other": int(g["collisions_other"].sum()),
        })
    return pd.DataFrame(rows)


def _median(g: pd.DataFrame, col: str) -> float:
    """Median of a per-run column over the runs that have it (NaN: none; rows of an older store)."""
    x = g[col].dropna() if col in g else pd.Series(dtype=float)
    return float(x.median()) if len(x) else np.nan


def planner_order(planners, base: str = BASE) -> list[str]:
    """The base first, then the paper's order (nc, fifo, heur, opt), then any other by name."""
    known = [base, "nc", "fifo", "heur", "opt"]
    ps = list(dict.fromkeys(planners))
    return [p for p in known if p in ps] + sorted(p for p in ps if p not in known)


# ----------------------------------------------------------------------------- text


def format_cell(kind: str, unit: str, est: float, lo: float, hi: float) -> str:
    """'4.58 s [4.21, 4.97]' for a value, '0.89 [0.85, 0.93]' for a ratio, '–' for NaN."""
    if not np.isfinite(est):
        return "–"
    if kind == "ratio":
        ci = f" [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else ""
        return f"{est:.2f}{ci}"
    scale, fmt = (100.0, "{:.1f}") if unit == "%" else (1.0, "{:.2f}" if unit == "s" else "{:.0f}")
    ci = f" [{fmt.format(lo * scale)}, {fmt.format(hi * scale)}]" if np.isfinite(lo) else ""
    return f"{fmt.format(est * scale)} {unit}{ci}"


def wide_table(long: pd.DataFrame, share: float, metrics: tuple[Metric, ...] = METRICS) -> pd.DataFrame:
    """Display table at one CAV share: rows planners, columns metrics, text cells."""
    at = long[np.isclose(long["cav_share"], share)]
    units = {m.column: m for m in metrics}
    out = []
    for p in planner_order(at["planner"].unique()):
        row = {"planner": p}
        for m in metrics:
            r = at[(at["planner"] == p) & (at["metric"] == m.column)]
            row[m.label] = format_cell(r.iloc[0]["kind"], units[m.column].unit, *r.iloc[0][["estimate", "ci_low", "ci_high"]]) if len(r) else "–"
        n = at[at["planner"] == p]["n_scenarios"]
        row["scenarios"] = int(n.max()) if len(n) else 0
        out.append(row)
    return pd.DataFrame(out)


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of a small DataFrame (cells as str)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_cell(v) for v in r) + " |")
    return "\n".join(lines)


def _cell(v) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v).replace("|", "\\|")


# ----------------------------------------------------------------------------- the paper's claims

WAIT_ORDER = ("opt", "heur", "fifo", "nc", "none")  # claimed at 100 % CAVs: each waits at most as long as the next
OPT_CUT = 0.10  # claimed at 40 % CAVs: OPT cuts the waiting time by more than this share
ORDER_CLAIM = "at 100 % CAVs waiting time{what} opt <= heur <= fifo <= nc <= none"
CUT_CLAIM = f"at 40 % CAVs opt cuts waiting time{{what}} by more than {OPT_CUT * 100:.0f} %"
PET_MARGIN = 0.005  # non-inferiority margin of the critical-PET share (0.5 percentage points; paper: 0.0-0.4 %)


def bootstrap_diff(base: np.ndarray, other: np.ndarray, *, n_boot: int = N_BOOT, level: float = LEVEL,
                   rng: np.random.Generator | None = None) -> tuple[float, float, float]:
    """mean(other - base) over S paired scenarios and its paired bootstrap percentile CI."""
    d = np.asarray(other, float) - np.asarray(base, float)
    return bootstrap_mean(d, n_boot=n_boot, level=level, rng=rng)


def _verdict(lo: float, hi: float, ok_if_hi_below: float, bad_if_lo_above: float) -> str:
    """'yes' when the CI lies on the claimed side, 'no' when it lies on the other, else 'inconclusive'."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "inconclusive"
    if hi <= ok_if_hi_below:
        return "yes"
    if lo > bad_if_lo_above:
        return "no"
    return "inconclusive"


def _paired(df: pd.DataFrame, share: float | None, column: str, planners: list[str]) -> pd.DataFrame:
    """wide[scenario, planner] of one metric at one CAV share (None: every share > 0, the share joins
    the scenario key), complete rows only."""
    at = df[np.isclose(df["cav_share"], share)] if share is not None else df[df["cav_share"] > 0]
    index = SCENARIO if share is not None else SCENARIO + ["cav_share"]
    if column not in at:
        return pd.DataFrame()
    wide = at.pivot_table(index=index, columns="planner", values=column, aggfunc="mean")
    have = [p for p in planners if p in wide]
    return wide[have].dropna()


def claims_table(runs: pd.DataFrame, *, n_boot: int = N_BOOT, seed: int = 0) -> pd.DataFrame:
    """The paper's claims, each with paired bootstrap 95 % intervals over scenarios.

    Columns: claim, holds ('yes' | 'no' | 'inconclusive' | 'no data'), evidence (text). A claim holds
    when every interval lies on its side; it fails when an interval lies wholly on the other side.
    1. at 100 % CAVs: wait(opt) <= wait(heur) <= wait(fifo) <= wait(nc) <= wait(none) (paired
       difference of each neighbour pair <= 0 s; an exact tie, as when both never wait, counts as
       holding); 2. at 40 % CAVs: wait(opt) / wait(none) < 0.9; 3. for every planner, over all CAV
       shares > 0: critical-PET share minus none's <= 0.5 percentage points. Claims 1 and 2 are on the
       default waiting time (every trip that entered, `wait_time_s`); rows 4 and 5 make them again on
       the completed-trip figure (`wait_time_completed_s`).
    """
    df = ok_runs(runs)
    rng = np.random.default_rng(seed)
    rows = [_order_claim(df, WAIT.column, ORDER_CLAIM.format(what=""), n_boot, rng),
            _cut_claim(df, WAIT.column, CUT_CLAIM.format(what=""), n_boot, rng)]

    others = [p for p in planner_order(df["planner"].unique()) if p != BASE]
    wide = _paired(df, None, "critical_pet_share", [BASE] + others)
    claim = f"critical PET (< 1 s) no worse than none (margin {PET_MARGIN * 100:.1f} pp, CAV shares > 0)"
    if BASE not in wide or len(wide.columns) < 2 or len(wide) == 0:
        rows.append({"claim": claim, "holds": "no data",
                     "evidence": _why_unpaired(df, None, "critical_pet_share", [BASE] + others, required=(BASE,))})
    else:
        verdicts, parts = [], []
        for p in [p for p in others if p in wide]:
            d, lo, hi = bootstrap_diff(wide[BASE].to_numpy(), wide[p].to_numpy(), n_boot=n_boot, rng=rng)
            verdicts.append(_verdict(lo, hi, PET_MARGIN, PET_MARGIN))
            parts.append(f"{p}−none {d * 100:+.2f} pp [{lo * 100:+.2f}, {hi * 100:+.2f}]")
        holds = "no" if "no" in verdicts else "yes" if all(v == "yes" for v in verdicts) else "inconclusive"
        rows.append({"claim": claim, "holds": holds,
                     "evidence": "; ".join(parts) + f" (none: {wide[BASE].mean() * 100:.2f} %, n = {plural(len(wide), 'scenario-share')})"})
    what = " (completed trips only)"
    rows += [_order_claim(df, WAIT_COMPLETED.column, ORDER_CLAIM.format(what=what), n_boot, rng),
             _cut_claim(df, WAIT_COMPLETED.column, CUT_CLAIM.format(what=what), n_boot, rng)]
    return pd.DataFrame(rows, columns=["claim", "holds", "evidence"])


def _order_claim(df: pd.DataFrame, column: str, claim: str, n_boot: int, rng: np.random.Generator) -> dict:
    """Claim 1 on one waiting-time column: paired differences of WAIT_ORDER's neighbours at 100 % CAVs."""
    wide = _paired(df, 1.0, column, list(WAIT_ORDER))
    present = [p for p in WAIT_ORDER if p in wide]
    if len(present) < 2 or len(wide) == 0:
        return {"claim": claim, "holds": "no data", "evidence": _why_unpaired(df, 1.0, column, list(WAIT_ORDER))}
    verdicts, parts = [], []
    for a, b in zip(present, present[1:]):
        # a difference, not a ratio: an order claim, and defined when b's mean waiting time is 0
        d, lo, hi = bootstrap_diff(wide[b].to_numpy(), wide[a].to_numpy(), n_boot=n_boot, rng=rng)
        verdicts.append(_verdict(lo, hi, 0.0, 0.0))
        parts.append(f"{a}−{b} {d:+.2f} s [{lo:+.2f}, {hi:+.2f}]" if np.isfinite(lo) else f"{a}−{b} {d:+.2f} s")
    missing = [p for p in WAIT_ORDER if p not in present]
    holds = "no" if "no" in verdicts else "yes" if all(v == "yes" for v in verdicts) and not missing else "inconclusive"
    note = f"; missing planners: {', '.join(missing)}" if missing else ""
    return {"claim": claim, "holds": holds,
            "evidence": "; ".join(parts) + f" (paired differences of mean waiting time, n = {plural(len(wide), 'scenario')}){note}"}


def _cut_claim(df: pd.DataFrame, column: str, claim: str, n_boot: int, rng: np.random.Generator) -> dict:
    """Claim 2 on one waiting-time column: opt / none at 40 % CAVs below 1 - OPT_CUT."""
    wide = _paired(df, 0.4, column, ["none", "opt"])
    if {"none", "opt"} - set(wide) or len(wide) == 0:
        return {"claim": claim, "holds": "no data",
                "evidence": _why_unpaired(df, 0.4, column, ["none", "opt"], required=("none", "opt"))}
    r, lo, hi = bootstrap_ratio(wide["none"].to_numpy(), wide["opt"].to_numpy(), n_boot=n_boot, rng=rng)
    limit = 1.0 - OPT_CUT  # strict: the whole interval below 0.9
    holds = "inconclusive" if not np.isfinite(hi) else "yes" if hi < limit else "no" if lo >= limit else "inconclusive"
    return {"claim": claim, "holds": holds,
            "evidence": f"opt/none {_fmt_ratio(r, lo, hi)} (cut {(1 - r) * 100:.0f} %, n = {plural(len(wide), 'scenario')})"}


def _why_unpaired(df: pd.DataFrame, share: float | None, column: str, planners: list[str], *,
                  required: tuple[str, ...] = ()) -> str:
    """Why `_paired` found no scenario where two of `planners` (with every `required` one) have a value
    of `column` at `share` (None: every share > 0): the real cause, for the claims table."""
    at = df[np.isclose(df["cav_share"], share)] if share is not None else df[df["cav_share"] > 0]
    where = f"at {share * 100:.0f} % CAVs" if share is not None else "with CAVs"
    ran = [p for p in planners if p in set(at["planner"])]
    lacking = [p for p in required if p not in ran]
    if lacking:
        return f"no runs of {', '.join(lacking)} {where}"
    if len(ran) < 2:
        return f"no runs {where}" if not ran else f"only {ran[0]} ran {where}: nothing to pair it with"
    runs = at[at["planner"].isin(ran)]
    if column not in runs:
        return f"the runs have no {column} column"
    empty = int(runs[column].isna().sum())
    why = NO_VALUE.get(column, "no value")
    label = next((m.label for m in METRICS + KIND_METRICS if m.column == column), column)
    if empty == len(runs):
        return f"{why} in any of the {len(runs)} runs {where}: no {label} to compare"
    return f"no scenario {where} where two of the planners both have a {label} ({why} in {empty} of {len(runs)} runs)"


def _fmt_ratio(r: float, lo: float, hi: float) -> str:
    if not np.isfinite(r):
        return "–"
    return f"{r:.2f} [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else f"{r:.2f}"


# ----------------------------------------------------------------------------- native vs SUMO

SIDE_METRICS = (WAIT, THROUGHPUT, STOPPED)


def simulator_of(runs: pd.DataFrame) -> pd.Series:
    """Per run the simulator that made it ('native' | 'sumo'), from the stored meta (older rows: native)."""
    import json

    def one(meta) -> str:
        try:
            d = json.loads(meta) if isinstance(meta, str) else (meta or {})
        except ValueError:
            return "native"
        return str(d.get("run", {}).get("simulator") or d.get("sim_options", {}).get("simulator") or "native")

    if "meta" not in runs:
        return pd.Series("native", index=runs.index)
    return runs["meta"].map(one)


def simulator_safety_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per simulator and CAV share: runs, collisions of each kind (sums) and the pooled critical-PET
    share (critical / conflicting pairs over all runs)."""
    df = ok_runs(runs).copy()
    df["simulator"] = simulator_of(df)
    rows = []
    for (sim, share), g in df.groupby(["simulator", "cav_share"], sort=True):
        conf = int(g["conflict_pairs"].sum())
        rows.append({"simulator": sim, "cav_share": share, "runs": len(g),
                     **{c: int(g[c].sum()) for c in ("collisions_cav_cav", "collisions_cav_hdv", "collisions_hdv_hdv")},
                     "critical_pairs": int(g["critical_pairs"].sum()), "conflict_pairs": conf,
                     "critical_pet_share": int(g["critical_pairs"].sum()) / conf if conf else np.nan})
    return pd.DataFrame(rows)


def simulator_table(runs: pd.DataFrame, *, n_boot: int = N_BOOT, seed: int = 0) -> pd.DataFrame:
    """Side by side per (cav_share, planner): each simulator's `comparison_table` cell of each metric
    (none: value, others: ratio to none with its CI, paired within the simulator), and for the
    ratios whether the simulators agree on the gain: 'yes' when both CIs lie on the same side of 1
    or both contain 1, 'no' when they lie on opposite sides, 'partly' otherwise."""
    df = ok_runs(runs).copy()
    df["simulator"] = simulator_of(df)
    sims = sorted(df["simulator"].unique(), key=lambda s: (s != "native", s))
    longs = {s: comparison_table(df[df["simulator"] == s], n_boot=n_boot, seed=seed) for s in sims}
    order = planner_order(df["planner"].unique())
    keys = sorted({(r.cav_share, r.planner) for lg in longs.values() for r in lg.itertuples()},
                  key=lambda k: (k[0], order.index(k[1])))
    rows = []
    for share, p in keys:
        row = {"cav_share": share, "planner": p}
        for m in SIDE_METRICS:
            sides = []
            for s in sims:
                lg = longs[s]
                r = lg[np.isclose(lg["cav_share"], share) & (lg["planner"] == p) & (lg["metric"] == m.column)]
                if len(r):
                    r0 = r.iloc[0]
                    row[f"{m.label} ({s})"] = format_cell(r0["kind"], m.unit, r0["estimate"], r0["ci_low"], r0["ci_high"])
                    sides.append(_side(r0) if r0["kind"] == "ratio" else None)
                else:
                    row[f"{m.label} ({s})"] = "–"
                    sides.append(None)
            if p != BASE and len(sims) > 1:
                row[f"{m.label} agree"] = _agree(sides)
        rows.append(row)
    return pd.DataFrame(rows)


def _side(r) -> int | None:
    """-1 / +1: the ratio's CI lies below / above 1; 0: it contains 1; None: undefined."""
    lo, hi = r["ci_low"], r["ci_high"]
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return None
    return -1 if hi < 1 else 1 if lo > 1 else 0


def _agree(sides: list) -> str:
    if any(s is None for s in sides):
        return "–"
    if len(set(sides)) == 1:
        return "yes"
    return "no" if (-1 in sides and 1 in sides) else "partly"
