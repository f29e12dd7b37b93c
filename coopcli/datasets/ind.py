"""Reader for the levelX layout (inD, rounD, exiD, uniD): `XX_recordingMeta.csv`,
`XX_tracksMeta.csv`, `XX_tracks.csv` (+ `XX_background.png`, not read).

Converted once: heading degrees -> radians, speed = |(xVelocity, yVelocity)|, a = lonAcceleration,
t = frame / frameRate. Unknown columns (exiD/uniD list columns such as `laneletId`) are ignored.
Frame: local, with UTM = local + (xUtmOrigin, yUtmOrigin) from the recordingMeta.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.datasets.canonical import AGENT_CLASS_DTYPE, AgentClass, Recording, TrackFrame, make_tracks, string_column
from coopcli.datasets.checks import csv_line, integer, numeric
from coopcli.datasets.errors import DatasetFormatError
from coopcli.map.network import FrameKind

# levelX class names -> canonical (inD: car, truck_bus, bicycle, pedestrian; rounD adds the rest).
CLASS_MAP: dict[str, AgentClass] = {
    "car": AgentClass.CAR,
    "van": AgentClass.CAR,
    "truck_bus": AgentClass.TRUCK,
    "truck": AgentClass.TRUCK,
    "bus": AgentClass.BUS,
    "trailer": AgentClass.OTHER,
    "motorcycle": AgentClass.MOTORCYCLE,
    "bicycle": AgentClass.BICYCLE,
    "pedestrian": AgentClass.PEDESTRIAN,
}

TRACK_COLUMNS = ("recordingId", "trackId", "frame", "xCenter", "yCenter", "heading", "xVelocity", "yVelocity", "lonAcceleration")
META_COLUMNS = ("recordingId", "trackId", "width", "length", "class")
RECORDING_COLUMNS = ("recordingId", "frameRate", "xUtmOrigin", "yUtmOrigin")
# numeric columns of the tracks file read as float64 (a text value makes the fast read fail; the
# slow path then names the first bad value)
TRACK_FLOATS = ("xCenter", "yCenter", "heading", "xVelocity", "yVelocity", "lonAcceleration")


def recording_files(tracks_csv: Path) -> dict[str, Path]:
    """The four files of the recording whose `XX_tracks.csv` is given."""
    prefix = tracks_csv.name[: -len("tracks.csv")]
    folder = tracks_csv.parent
    return {
        "tracks": tracks_csv,
        "tracksMeta": folder / f"{prefix}tracksMeta.csv",
        "recordingMeta": folder / f"{prefix}recordingMeta.csv",
        "background": folder / f"{prefix}background.png",
    }


def _read_csv(path: Path, columns: tuple[str, ...], floats: tuple[str, ...] = ()) -> pd.DataFrame:
    """The given columns of a CSV (others ignored). Fast path: the pyarrow engine with float64
    dtypes; any failure (text in a number column, ragged rows) retries with the C engine and no
    dtypes, so the checks after it can name the first bad value."""
    if not path.is_file():
        raise DatasetFormatError("file not found (a levelX recording needs XX_tracks.csv, XX_tracksMeta.csv and XX_recordingMeta.csv)", path=str(path))
    if path.stat().st_size == 0:
        raise DatasetFormatError("empty file (no header line)", path=str(path))
    try:
        header = pd.read_csv(path, nrows=0).columns
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as e:
        raise DatasetFormatError(f"not a readable CSV ({e.__class__.__name__}: {_first_line(e)})", path=str(path)) from None
    header = [str(c).strip() for c in header]
    missing = [c for c in columns if c not in header]
    if missing:
        raise DatasetFormatError(f"missing columns {missing}", path=str(path))
    try:
        return pd.read_csv(path, usecols=list(columns), engine="pyarrow", dtype={c: "float64" for c in floats})
    except Exception:  # noqa: BLE001 - any fast-path failure: the C engine below reports it precisely
        pass
    try:
        return pd.read_csv(path, usecols=list(columns), skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as e:
        raise DatasetFormatError(f"not a readable CSV ({e.__class__.__name__}: {_first_line(e)})", path=str(path)) from None


def _first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else ""


def _same_recording(df: pd.DataFrame, path: Path, rec_number: int) -> None:
    ids = integer(df, "recordingId", str(path))
    bad = np.flatnonzero(ids != rec_number)
    if len(bad):
        raise DatasetFormatError(
            f"recordingId {ids[bad[0]]} at {csv_line(int(bad[0]))} differs from the recordingMeta's {rec_number} "
            "(files of different recordings mixed?)",
            path=str(path),
        )


def read_ind(tracks_csv: Path) -> Recording:
    """Read one levelX recording (given by its `XX_tracks.csv`) into canonical form."""
    files = recording_files(Path(tracks_csv))
    rec_path, meta_path, tracks_path = (str(files[k]) for k in ("recordingMeta", "tracksMeta", "tracks"))
    rec = _read_csv(files["recordingMeta"], RECORDING_COLUMNS)
    if len(rec) != 1:
        raise DatasetFormatError(f"expected one row, found {len(rec)}", path=rec_path)
    frame_rate = float(numeric(rec, "frameRate", rec_path)[0])
    if frame_rate <= 0:
        raise DatasetFormatError(f"frameRate must be > 0, got {frame_rate:g}", path=rec_path, where=csv_line(0))
    rec_number = int(integer(rec, "recordingId", rec_path)[0])
    rec_id = f"{rec_number:02d}"
    origin = (float(numeric(rec, "xUtmOrigin", rec_path)[0]), float(numeric(rec, "yUtmOrigin", rec_path)[0]))

    meta = _read_csv(files["tracksMeta"], META_COLUMNS)
    _same_recording(meta, files["tracksMeta"], rec_number)
    meta_ids = integer(meta, "trackId", meta_path)
    dup = pd.Index(meta_ids).duplicated()
    if dup.any():
        i = int(np.flatnonzero(dup)[0])
        raise DatasetFormatError(f"trackId {meta_ids[i]} listed twice (again at {csv_line(i)})", path=meta_path)
    meta_width = numeric(meta, "width", meta_path, finite=False)
    meta_length = numeric(meta, "length", meta_path, finite=False)
    names = meta["class"].astype(str).str.strip().str.lower()
    meta_class = names.map(lambda n: CLASS_MAP.get(n, AgentClass.OTHER).value).to_numpy()

    tr = _read_csv(files["tracks"], TRACK_COLUMNS, TRACK_FLOATS)
    if tr.empty:
        raise DatasetFormatError("no track rows (only the header line): an empty recording", path=tracks_path)
    _same_recording(tr, files["tracks"], rec_number)
    tid = integer(tr, "trackId", tracks_path)
    frame = integer(tr, "frame", tracks_path)
    cols = {c: numeric(tr, c, tracks_path) for c in ("xCenter", "yCenter", "heading", "xVelocity", "yVelocity")}
    lon_acc = numeric(tr, "lonAcceleration", tracks_path, finite=False)
    # rows -> tracksMeta rows; both ways: every track has a meta row and every meta row has samples
    order = np.argsort(meta_ids, kind="stable")
    pos = np.clip(np.searchsorted(meta_ids[order], tid), 0, max(len(meta_ids) - 1, 0))
    found = (meta_ids[order][pos] == tid) if len(meta_ids) else np.zeros(len(tid), bool)
    if not found.all():
        unknown = np.unique(tid[~found])
        raise DatasetFormatError(
            f"tracks {unknown[:5].tolist()} ({len(unknown)} in all) have no row in {files['tracksMeta'].name}", path=tracks_path,
            where=csv_line(int(np.flatnonzero(~found)[0])),
        )
    row = order[pos]
    unused = np.setdiff1d(meta_ids, tid)
    if len(unused):
        raise DatasetFormatError(
            f"tracksMeta lists tracks {unused[:5].tolist()} ({len(unused)} in all) that have no rows in {files['tracks'].name}",
            path=meta_path,
        )
    vx, vy = cols["xVelocity"], cols["yVelocity"]
    return Recording(
        recording_id=rec_id,
        tracks=make_tracks(
            {
                "recording_id": string_column(np.zeros(len(tr), dtype=np.int64), [rec_id]),
                "track_id": tid,
                "t": frame / frame_rate,
                "x": cols["xCenter"],
                "y": cols["yCenter"],
                "heading": np.radians(cols["heading"]),
                "v": np.hypot(vx, vy),
                "a": lon_acc,
                "length": meta_length[row],
                "width": meta_width[row],
                "agent_class": pd.Categorical.from_codes(
                    pd.Categorical(meta_class, categories=AGENT_CLASS_DTYPE.categories).codes[row], dtype=AGENT_CLASS_DTYPE
                ),
            },
            where=tracks_path,
        ),
        frame=TrackFrame(kind=FrameKind.LOCAL, utm_origin=origin),
        frame_rate=frame_rate,
        source=tracks_path,
    )

