"""Files of a run: the plan log (JSON lines, one per planner cycle), the tracks table (Parquet) and
the whole run as saved by `coop simulate --save-tracks` (<run id>.npz, read back by `load_run`).

Plan-log line: {"t": s, "run_ms": ms, "fallback": bool, "dropped": bool (realtime overrun),
"priority": [[i, j], ...], "maneuvers": [{"cav": slot, "trip": id, "constraints": [[s, t_min, t_max]],
"zones": [zone per constraint], "nc": [slots]}]} with null for an unbounded t_min / t_max.
Tracks: the canonical table of FORMATS.md (recording_id, track_id = trip, t, x, y, heading, v, a,
length, width, agent_class).
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.errors import CoopError
from coopcli.simulation.run import SimRun


class RunFileError(CoopError):
    """A saved run or plan log that cannot be read."""


class PlanLog:
    """Collects plan-log records; pass `log.append` as simulate_run's on_cycle."""

    def __init__(self) -> None:
        self.records: list[dict] = []

    def append(self, record: dict) -> None:
        self.records.append(record)


def write_plan_log(path: str | Path, records: Iterable[dict]) -> Path:
    """Write records as JSON lines (one per cycle)."""
    path = Path(path)
    with path.open("w", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r, separators=(",", ":")) + "\n")
    return path


def read_plan_log(path: str | Path) -> list[dict]:
    """The records of a plan log (JSON lines); a line that is not a JSON object names its line number."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RunFileError("plan log not found", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise RunFileError(f"cannot read plan log: {e}", path=str(path)) from None
    records = []
    for k, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            raise RunFileError(f"not a plan-log record: {e.msg}", path=str(path), where=f"line {k}") from None
        if not isinstance(rec, dict) or not isinstance(rec.get("t"), (int, float)):
            raise RunFileError("not a plan-log record (a JSON object with a time 't')", path=str(path), where=f"line {k}")
        records.append(rec)
    return records


_STEP_FIELDS = ("route", "trip", "s", "v", "a", "x", "y", "heading")  # (T, N) each
_SLOT_FIELDS = ("slot_is_cav", "length", "width")  # (N,) each
_COUNT_FIELDS = ("n_aborts", "tmin_violations", "n_deadlocks")  # saved as 0-d arrays


def load_run(path: str | Path) -> SimRun:
    """The `SimRun` saved by `coop simulate --save-tracks DIR` as DIR/<run id>.npz (its arrays, meta as a
    JSON string). Fields newer than the file take their defaults; a missing array or one of the wrong
    shape names the field."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise RunFileError("saved run not found", path=str(path)) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise RunFileError(f"not a saved run (.npz from coop simulate --save-tracks): {e}", path=str(path)) from None
    fields = {f.name: f for f in dataclasses.fields(SimRun)}
    required = [n for n, f in fields.items() if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [n for n in required if n not in arrays]
    if missing:
        raise RunFileError(f"not a saved run: no {', '.join(missing)}", path=str(path))
    try:
        meta = json.loads(str(arrays.pop("meta"))) if "meta" in arrays else {}
    except json.JSONDecodeError as e:
        raise RunFileError(f"meta is not JSON: {e.msg}", path=str(path), where="meta") from None
    t = arrays["t"]
    shape = (len(t), len(arrays["length"]))
    for name in _STEP_FIELDS:
        if arrays[name].shape != shape:
            raise RunFileError(f"shape {arrays[name].shape}, expected (steps, slots) = {shape}", path=str(path), where=name)
    for name in _SLOT_FIELDS:
        if arrays[name].shape != shape[1:]:
            raise RunFileError(f"shape {arrays[name].shape}, expected (slots,) = {shape[1:]}", path=str(path), where=name)
    values = {k: v for k, v in arrays.items() if k in fields}
    values["coll_kind"] = values["coll_kind"].astype(object)  # CollisionKind values, as the simulator has them
    for name in _COUNT_FIELDS:
        if name in values:
            values[name] = int(values[name])
    return SimRun(**values, meta=meta)


def recording_id(run: SimRun) -> str:
    m = run.meta
    return f"{m.get('map', 'map')}/{m.get('planner', '?')}/{m.get('cav_share', 0):.2f}/{m.get('seed', 0)}"


def tracks_table(run: SimRun) -> pd.DataFrame:
    """The run's trajectories as the canonical tracks table (one row per trip and step)."""
    from coopcli.datasets.canonical import make_tracks

    step, slot = np.nonzero(run.trip >= 0)
    return make_tracks({
        "recording_id": np.full(len(step), recording_id(run)),
        "track_id": run.trip[step, slot].astype(np.int64),
        "t": run.t[step],
        "x": run.x[step, slot], "y": run.y[step, slot], "heading": run.heading[step, slot],
        "v": run.v[step, slot], "a": run.a[step, slot],
        "length": run.length[slot], "width": run.width[slot],
        "agent_class": np.full(len(step), "car"),
    }, where="simulated run")


def save_tracks(run: SimRun, path: str | Path) -> Path:
    """Write `tracks_table(run)` as Parquet."""
    path = Path(path)
    tracks_table(run).to_parquet(path, index=False)
    return path
