"""Reader for INTERACTION track files: `recorded_trackfiles/<SCENARIO>/vehicle_tracks_NNN.csv`
(`track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,psi_rad,length,width`, 10 Hz) and, when
present beside it, `pedestrian_tracks_NNN.csv` (`track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy`,
track ids `P1`, `P2`, ...).

Converted once: t = timestamp_ms / 1000, v = |(vx, vy)|, a = dv/dt per track (the files have no
acceleration), pedestrian heading = atan2(vy, vx), pedestrian length/width NaN (not given).
Pedestrian track `Pn` gets track_id PEDESTRIAN_ID_BASE + n so ids stay unique integers.
Frame: the map's local frame (the Lanelet2 maps are projected around lat/lon origin (0, 0)).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.datasets.canonical import AgentClass, Recording, TrackFrame, derivative, make_tracks
from coopcli.datasets.checks import integer, numeric
from coopcli.datasets.errors import DatasetFormatError
from coopcli.map.network import FrameKind

FRAME_RATE = 10.0  # [Hz]
PEDESTRIAN_ID_BASE = 1_000_000
HEADER = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy", "psi_rad", "length", "width")
PEDESTRIAN_HEADER = HEADER[:8]
VEHICLE_FILE = re.compile(r"^vehicle_tracks_(\d+)\.csv$")

CLASS_MAP: dict[str, AgentClass] = {
    "car": AgentClass.CAR,
    "truck": AgentClass.TRUCK,
    "bus": AgentClass.BUS,
    "motorcycle": AgentClass.MOTORCYCLE,
    "bicycle": AgentClass.BICYCLE,
    "pedestrian": AgentClass.PEDESTRIAN,
    "pedestrian/bicycle": AgentClass.PEDESTRIAN,  # the dataset does not tell them apart
}


def pedestrian_file(vehicle_csv: Path) -> Path:
    return vehicle_csv.with_name(vehicle_csv.name.replace("vehicle_tracks_", "pedestrian_tracks_"))


def recording_name(vehicle_csv: Path) -> str:
    """`<SCENARIO>/<NNN>` for `.../<SCENARIO>/vehicle_tracks_NNN.csv`."""
    m = VEHICLE_FILE.match(vehicle_csv.name)
    num = m.group(1) if m else vehicle_csv.stem
    return f"{vehicle_csv.parent.name}/{num}"


def _read(path: Path, header: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise DatasetFormatError("file not found", path=str(path))
    if path.stat().st_size == 0:
        raise DatasetFormatError("empty file (no header line)", path=str(path))
    try:
        df = pd.read_csv(path, dtype={"track_id": str, "agent_type": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise DatasetFormatError(f"not a readable CSV ({e.__class__.__name__})", path=str(path)) from None
    missing = [c for c in header if c not in df.columns]
    if missing:
        raise DatasetFormatError(f"missing columns {missing}", path=str(path))
    if df.empty and header is HEADER:  # a pedestrian file may be empty: a recording without pedestrians
        raise DatasetFormatError("no track rows (only the header line): an empty recording", path=str(path))
    return df


def _ids(raw: pd.Series, pedestrian: bool, path: Path) -> np.ndarray:
    s = raw.astype(str).str.strip()
    if pedestrian:
        s = s.str.lstrip("Pp")
    ids = pd.to_numeric(s, errors="coerce")
    if ids.isna().any():
        i = int(np.flatnonzero(ids.isna().to_numpy())[0])
        raise DatasetFormatError(f"bad track_id '{raw.iloc[i]}' at line {i + 2}", path=str(path))
    out = ids.to_numpy(np.int64)
    return out + PEDESTRIAN_ID_BASE if pedestrian else out


def read_interaction(vehicle_csv: Path) -> Recording:
    """Read one INTERACTION recording (vehicle file + pedestrian file if present) into canonical form."""
    vehicle_csv = Path(vehicle_csv)
    rec_id = recording_name(vehicle_csv)
    parts = []
    veh = _read(vehicle_csv, HEADER)
    parts.append((veh, False, vehicle_csv))
    ped_csv = pedestrian_file(vehicle_csv)
    if ped_csv.is_file() and ped_csv != vehicle_csv:
        parts.append((_read(ped_csv, PEDESTRIAN_HEADER), True, ped_csv))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("track_id", "t", "x", "y", "heading", "v", "length", "width", "agent_class")}
    for df, ped, path in parts:
        where = str(path)
        vx, vy = numeric(df, "vx", where), numeric(df, "vy", where)
        n = len(df)
        cols["track_id"].append(_ids(df["track_id"], ped, path))
        integer(df, "frame_id", where)
        cols["t"].append(numeric(df, "timestamp_ms", where) / 1000.0)
        cols["x"].append(numeric(df, "x", where))
        cols["y"].append(numeric(df, "y", where))
        cols["v"].append(np.hypot(vx, vy))
        if ped:
            cols["heading"].append(np.arctan2(vy, vx))
            cols["length"].append(np.full(n, np.nan))
            cols["width"].append(np.full(n, np.nan))
        else:
            cols["heading"].append(numeric(df, "psi_rad", where))
            cols["length"].append(numeric(df, "length", where, finite=False))
            cols["width"].append(numeric(df, "width", where, finite=False))
        names = df["agent_type"].astype(str).str.strip().str.lower()
        cols["agent_class"].append(names.map(lambda k: CLASS_MAP.get(k, AgentClass.OTHER).value).to_numpy())
    data: dict[str, object] = {k: np.concatenate(v) for k, v in cols.items()}
    n_rows = len(data["t"])  # type: ignore[arg-type]
    data["recording_id"] = np.full(n_rows, rec_id, dtype=object)
    data["a"] = np.zeros(n_rows)
    tracks = make_tracks(data, where=str(vehicle_csv))
    tid = tracks["track_id"].to_numpy()
    start = np.r_[True, tid[1:] != tid[:-1]]
    tracks["a"] = derivative(tracks["v"].to_numpy(), tracks["t"].to_numpy(), start)
    return Recording(
        recording_id=rec_id,
        tracks=tracks,
        frame=TrackFrame(kind=FrameKind.LOCAL),
        frame_rate=FRAME_RATE,
        source=str(vehicle_csv),
    )
