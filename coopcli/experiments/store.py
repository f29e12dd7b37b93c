"""The results store of a sweep: one embedded SQLite file, one row per run.

Table `runs`: run_id (primary key), map, map_path, scene_kind, planner, cav_share, seed, status
('ok' | 'error'), error (text of the exception, NULL when ok), one column per `RunMetrics` field,
elapsed_s (wall time of the run; of a batch of runs stepped together, the batch's over its runs, meta
"batch" its size), meta (JSON: the settings `sim_options`, the SimRun's meta, host),
created (ISO 8601 UTC). Table `info`: key/value (schema_version, last sweep spec as JSON).

A store is marked at creation: the SQLite header's application_id is `APPLICATION_ID` ('coop'), so
`-o` pointed at any other file (an openDD trajectories database, a store of another tool) is refused
before anything is written to it. Stores written before the mark are recognised by their schema
(exactly the tables runs and info, with run_id, status and schema_version) and marked when resumed.

Only the parent process writes (one connection, one transaction per result), so no lock contention
with parallel workers; WAL mode lets `coop report` read while a sweep writes. An error row is
replaced when the run succeeds later; an ok row is never rerun (`ok_ids`).

Rows of an older coop keep what they meant. Before `METRICS_VERSION` 2 the columns wait_time_s,
stopped_share and trips_measured counted completed trips only (`coopcli.metrics.run_metrics`). Such a
row has metrics_version 1 (set when the column is added to its store); `to_frame` gives it under
today's names (wait_time_completed_s, stopped_share_completed, trips_completed) and leaves the default
figures empty, and `ok_ids` leaves it out, so a resumed sweep reruns it with today's metrics.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from coopcli.experiments.errors import SweepError
from coopcli.experiments.settings import settings_of_meta
from coopcli.metrics import METRICS_VERSION, RunMetrics

SCHEMA_VERSION = 1
APPLICATION_ID = int.from_bytes(b"coop", "big")  # SQLite header field marking a coop results store
KEY_COLUMNS = {"run_id": "TEXT PRIMARY KEY", "map": "TEXT", "map_path": "TEXT", "scene_kind": "TEXT",
               "planner": "TEXT", "cav_share": "REAL", "seed": "INTEGER", "status": "TEXT", "error": "TEXT"}
_SQL_TYPES = {"float": "REAL", "int": "INTEGER", "bool": "INTEGER"}
METRIC_COLUMNS = {f.name: _SQL_TYPES.get(getattr(f.type, "__name__", f.type), "REAL") for f in fields(RunMetrics)}
TAIL_COLUMNS = {"elapsed_s": "REAL", "meta": "TEXT", "created": "TEXT"}
COLUMNS = {**KEY_COLUMNS, **METRIC_COLUMNS, **TAIL_COLUMNS}
LEGACY_METRICS_VERSION = 1  # rows written before the metrics_version column
# metrics_version 1 column -> today's column of the same figure (the default figures did not exist)
LEGACY_RENAMES = {"wait_time_s": "wait_time_completed_s", "stopped_share": "stopped_share_completed",
                  "trips_measured": "trips_completed"}


class ResultsStore:
    """A sweep's SQLite results file. Use as a context manager or call `close()`."""

    def __init__(self, path: Path, *, create: bool = True) -> None:
        """Open the store at `path`. create: make a new store when `path` is missing or empty (else the
        store must exist); either way an existing file that is not a coop results store is refused."""
        self.path = Path(path)
        fresh = not self.path.exists() or (self.path.is_file() and self.path.stat().st_size == 0)
        if not create and fresh:
            raise SweepError("results store not found" if not self.path.exists() else "empty file, not a coop results store",
                             path=str(self.path))
        if self.path.exists() and not self.path.is_file():
            raise SweepError("not a coop results store (a folder); give a file", path=str(self.path))
        if create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, timeout=30.0)
            if not fresh:
                self._check_coop_store(mark=create)  # before anything (even the journal mode) is written
            self._db.execute("PRAGMA journal_mode=WAL")
            if fresh:
                self._create_schema()
            elif create:
                self._add_missing_columns()
        except sqlite3.DatabaseError as e:
            self._db.close()
            raise SweepError(f"not a coop results store ({e})", path=str(self.path)) from None
        except SweepError:
            self._db.close()
            raise

    def _check_coop_store(self, *, mark: bool) -> None:
        """Refuse a file that is not a coop results store; mark an unmarked store of the old schema."""
        tables = sorted(r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")
                        if not r[0].startswith("sqlite_"))
        if self._db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID:
            if "runs" not in tables or "info" not in tables:
                raise SweepError("a damaged coop results store (no runs or info table)", path=str(self.path))
            return
        if tables == ["info", "runs"]:
            have = {r[1] for r in self._db.execute("PRAGMA table_info(runs)")}
            keys = {r[0] for r in self._db.execute("SELECT key FROM info")}
            if {"run_id", "status", "map", "planner", "cav_share", "seed"} <= have and "schema_version" in keys:
                if mark:  # a store of before the mark
                    self._db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                return
        shown = ", ".join(tables[:5]) + (", ..." if len(tables) > 5 else "")
        what = f"an SQLite database with the table(s) {shown}" if tables else "an SQLite database without tables"
        raise SweepError(f"not a coop results store ({what}); give -o a new file or a store of `coop simulate`",
                         path=str(self.path))

    def _create_schema(self) -> None:
        cols = ", ".join(f'"{k}" {v}' for k, v in COLUMNS.items())
        with self._db:
            self._db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            self._db.execute(f"CREATE TABLE runs ({cols})")
            self._db.execute("CREATE TABLE info (key TEXT PRIMARY KEY, value TEXT)")
            self._db.execute("INSERT INTO info VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))

    def _add_missing_columns(self) -> None:
        """An older store: add new metric columns (NULL for old rows)."""
        have = {r[1] for r in self._db.execute("PRAGMA table_info(runs)")}
        missing = [k for k in COLUMNS if k not in have]
        if missing:
            with self._db:
                for k in missing:
                    self._db.execute(f'ALTER TABLE runs ADD COLUMN "{k}" {COLUMNS[k]}')
                if "metrics_version" in missing:  # every row there is was written before the column
                    self._db.execute("UPDATE runs SET metrics_version = ?", (LEGACY_METRICS_VERSION,))

    # -------------------------------------------------------------- writing

    def record(self, row: dict[str, Any]) -> None:
        """Insert or replace one run's row (keys: columns; meta may be a dict; created is filled in)."""
        row = dict(row)
        if row.get("run_id") is None or row.get("status") not in ("ok", "error"):
            raise ValueError("a row needs run_id and status 'ok' or 'error'")
        if isinstance(row.get("meta"), dict):
            row["meta"] = json.dumps(row["meta"], sort_keys=True, default=str)
        row.setdefault("created", datetime.now(timezone.utc).isoformat(timespec="milliseconds"))
        unknown = set(row) - set(COLUMNS)
        if unknown:
            raise ValueError(f"unknown columns: {sorted(unknown)}")
        cols = list(row)
        sql = f"INSERT OR REPLACE INTO runs ({', '.join(repr(c) for c in cols)}) VALUES ({', '.join('?' * len(cols))})"
        with self._db:
            self._db.execute(sql, [_sql_value(row[c]) for c in cols])

    def set_info(self, key: str, value: str) -> None:
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO info VALUES (?, ?)", (key, value))

    # -------------------------------------------------------------- reading

    def ok_ids(self) -> set[str]:
        """Runs that are ok with today's metrics (a row of an older metrics version is to be rerun)."""
        if "metrics_version" not in self._columns():
            return set()
        sql = "SELECT run_id FROM runs WHERE status = 'ok' AND (metrics_version IS NULL OR metrics_version >= ?)"
        return {r[0] for r in self._db.execute(sql, (METRICS_VERSION,))}

    def _columns(self) -> set[str]:
        return {r[1] for r in self._db.execute("PRAGMA table_info(runs)")}

    def counts(self) -> dict[str, int]:
        return dict(self._db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())

    def settings_counts(self) -> dict[str, int]:
        """settings key (`experiments.settings`) -> number of rows of those settings."""
        out: dict[str, int] = {}
        for (meta,) in self._db.execute("SELECT meta FROM runs"):
            key = settings_of_meta(meta)
            out[key] = out.get(key, 0) + 1
        return out

    def info(self) -> dict[str, str]:
        return dict(self._db.execute("SELECT key, value FROM info").fetchall())

    def to_frame(self) -> pd.DataFrame:
        """Every row as a DataFrame (columns as in the table; booleans as bool)."""
        df = _today_names(pd.read_sql_query("SELECT * FROM runs ORDER BY map, planner, cav_share, seed", self._db))
        for c in METRIC_COLUMNS:
            if c in df and _is_bool(c):
                df[c] = df[c].astype("boolean")
        return df

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _today_names(df: pd.DataFrame) -> pd.DataFrame:
    """Rows of metrics version 1 under today's column names (see the module docstring)."""
    if "metrics_version" not in df:  # a store opened read-only that predates the column
        df = df.assign(metrics_version=LEGACY_METRICS_VERSION)
    old = df["metrics_version"] == LEGACY_METRICS_VERSION
    if not old.any():
        return df
    df = df.copy()
    for was, now in LEGACY_RENAMES.items():
        if was in df:
            if now not in df:
                df[now] = np.nan
            df.loc[old, now] = df.loc[old, was]
            if was in METRIC_COLUMNS:
                df.loc[old, was] = np.nan
    return df.drop(columns=[c for c in LEGACY_RENAMES if c not in COLUMNS and c in df])


def _is_bool(name: str) -> bool:
    f = {f.name: f for f in fields(RunMetrics)}[name]
    return getattr(f.type, "__name__", f.type) == "bool"


def _sql_value(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if hasattr(v, "item"):  # numpy scalar
        return v.item()
    return v
