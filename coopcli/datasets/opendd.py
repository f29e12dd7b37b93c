"""Reader for openDD trajectories: `trajectories_rdbN_v3.sqlite`, one table per measurement
(`rdb1_1` ... `rdb1_153`) with columns ID, TIMESTAMP [s], OBJID, UTM_X, UTM_Y [m, UTM 32N],
UTM_ANGLE [rad], V [m/s], ACC, ACC_LAT, ACC_TAN [m/s^2], CLASS (text), WIDTH, LENGTH [m], TRAILER_ID.

The database is opened read-only (`file:...?mode=ro` URI): a reader never changes a download.
A track is (table, OBJID): recording_id = table name, track_id = OBJID. a = ACC_TAN when the
column is present (the tangential, i.e. longitudinal, acceleration), else ACC.
"""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pandas as pd

from coopcli.datasets.canonical import AgentClass, Recording, TrackFrame, make_tracks, string_column
from coopcli.datasets.checks import integer, numeric
from coopcli.datasets.errors import DatasetFormatError
from coopcli.map.network import FrameKind

UTM_ZONE = 32
FRAME_RATE = 29.97  # [Hz]
TABLE_NAME = re.compile(r"^rdb\d+_\d+$")
REQUIRED = ("TIMESTAMP", "OBJID", "UTM_X", "UTM_Y", "UTM_ANGLE", "V", "CLASS", "WIDTH", "LENGTH")

CLASS_MAP: dict[str, AgentClass] = {
    "car": AgentClass.CAR,
    "medium vehicle": AgentClass.TRUCK,  # vans and transporters
    "heavy vehicle": AgentClass.TRUCK,
    "bus": AgentClass.BUS,
    "trailer": AgentClass.OTHER,  # towed by another track (TRAILER_ID)
    "motorcycle": AgentClass.MOTORCYCLE,
    "bicycle": AgentClass.BICYCLE,
    "pedestrian": AgentClass.PEDESTRIAN,
}


def connect_readonly(path: Path) -> sqlite3.Connection:
    """Open an SQLite file read-only; `DatasetFormatError` if it is missing or not SQLite."""
    path = Path(path)
    if not path.is_file():
        raise DatasetFormatError("file not found", path=str(path))
    if path.stat().st_size == 0:
        raise DatasetFormatError("empty file (0 bytes), not an SQLite database", path=str(path))
    uri = f"file:{quote(str(path.resolve()))}?mode=ro"
    try:
        con = sqlite3.connect(uri, uri=True)
        con.execute("SELECT name FROM sqlite_master LIMIT 1").fetchall()
    except sqlite3.DatabaseError as e:
        raise DatasetFormatError(f"not an SQLite database ({e})", path=str(path)) from None
    return con


def _columns(con: sqlite3.Connection, table: str) -> list[str]:
    return [r[1] for r in con.execute(f'PRAGMA table_info("{table}")')]


def measurement_tables(path: Path) -> list[str]:
    """Names of the trajectory tables (`rdbN_k` with OBJID and UTM_X) in an openDD database,
    ordered by (N, k)."""
    con = connect_readonly(path)
    try:
        names = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        tables = [n for n in names if TABLE_NAME.match(n) and {"OBJID", "UTM_X"} <= set(_columns(con, n))]
    except sqlite3.DatabaseError as e:
        raise DatasetFormatError(f"corrupt SQLite database ({e})", path=str(path)) from None
    finally:
        con.close()
    return sorted(tables, key=lambda n: tuple(int(p) for p in n[3:].split("_")))


def read_opendd(path: Path, table: str) -> Recording:
    """Read one measurement (table) of an openDD trajectory database into canonical form."""
    path = Path(path)
    con = connect_readonly(path)
    where = f"{path}:{table}"
    try:
        if not TABLE_NAME.match(table) or table not in measurement_tables(path):
            raise DatasetFormatError(f"no measurement table '{table}'", path=str(path))
        cols = set(_columns(con, table))
        missing = [c for c in REQUIRED if c not in cols]
        if missing:
            raise DatasetFormatError(f"missing columns {missing}", path=where)
        acc = "ACC_TAN" if "ACC_TAN" in cols else ("ACC" if "ACC" in cols else "NULL")
        df = pd.read_sql_query(
            f'SELECT {"ID" if "ID" in cols else "rowid"} AS ROW_ID, TIMESTAMP, OBJID, UTM_X, UTM_Y, UTM_ANGLE, V, {acc} AS A, CLASS, WIDTH, LENGTH FROM "{table}"', con
        )
    except sqlite3.DatabaseError as e:
        raise DatasetFormatError(f"cannot read table ({e})", path=where) from None
    finally:
        con.close()
    if df.empty:
        raise DatasetFormatError("the measurement table has no rows: an empty recording", path=where)
    names = df["CLASS"].astype(str).str.strip().str.lower()
    classes = names.map(lambda n: CLASS_MAP.get(n, AgentClass.OTHER).value).to_numpy()
    ids = df["ROW_ID"].to_numpy()

    def label(i: int) -> str:
        return f"row ID {ids[i]}"

    finite = ("TIMESTAMP", "UTM_X", "UTM_Y", "UTM_ANGLE", "V")
    num = {c: numeric(df, c, where, finite=c in finite, label=label) for c in (*finite, "A", "WIDTH", "LENGTH")}
    objid = integer(df, "OBJID", where, label=label)
    return Recording(
        recording_id=table,
        tracks=make_tracks(
            {
                "recording_id": string_column(np.zeros(len(df), dtype=np.int64), [table]),
                "track_id": objid,
                "t": num["TIMESTAMP"],
                "x": num["UTM_X"],
                "y": num["UTM_Y"],
                "heading": num["UTM_ANGLE"],
                "v": np.abs(num["V"]),
                "a": num["A"],
                "length": num["LENGTH"],
                "width": num["WIDTH"],
                "agent_class": classes,
            },
            where=where,
        ),
        frame=TrackFrame(kind=FrameKind.UTM, utm_zone=UTM_ZONE),
        frame_rate=FRAME_RATE,
        source=where,
    )
