"""Recorded vehicle positions for choosing a map's scene (`coop import-map MAP --tracks FILE`).

The recording is any layout `find_recordings` reads (inD/levelX folder, openDD sqlite, INTERACTION
csv), every recording in it, brought into the map's frame as `align` does it (the frames' known
offset, then `offset`), or a canonical tracks Parquet file (`coop import-dataset` output, or any
table with the canonical columns) taken as already in the map's frame (plus `offset`). Only vehicles
count; each keeps up to SAMPLES_PER_TRACK evenly spaced positions (long-parked cars do not weigh more).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.datasets.align import _sample_rows, frame_offset
from coopcli.datasets.canonical import VEHICLE_CLASSES
from coopcli.datasets.detect import find_recordings
from coopcli.datasets.errors import DatasetFormatError
from coopcli.map.network import MapFrame
from coopcli.map.scene_select import TrackSample

SAMPLES_PER_TRACK = 50  # positions per vehicle track kept for the choice
_PARQUET_MAGIC = b"PAR1"


def _is_parquet(path: Path) -> bool:
    if not path.is_file():
        return False
    with open(path, "rb") as fh:
        return fh.read(4) == _PARQUET_MAGIC


def _vehicle_sample(tracks: pd.DataFrame, key: np.ndarray, dx: float, dy: float) -> tuple[np.ndarray, np.ndarray]:
    veh = tracks["agent_class"].astype(str).isin([c.value for c in VEHICLE_CLASSES]).to_numpy()
    xy = tracks[["x", "y"]].to_numpy(float)[veh] + np.array([dx, dy])
    k = key[veh]
    rows = _sample_rows(k, SAMPLES_PER_TRACK)
    return xy[rows], k[rows]


def read_track_sample(path: Path, frame: MapFrame, offset: tuple[float, float] = (0.0, 0.0), fmt: str = "auto") -> TrackSample:
    """Vehicle positions (map frame) of the recording(s) at `path` (module docstring).

    Raises DatasetFormatError when the file holds no recording or no vehicle."""
    path = Path(path)
    xys, keys = [], []
    if _is_parquet(path):
        try:
            tracks = pd.read_parquet(path)
        except Exception as e:  # pyarrow raises its own error family
            raise DatasetFormatError(f"not a readable Parquet tracks table: {e}", path=str(path)) from None
        missing = {"track_id", "x", "y", "agent_class"} - set(tracks.columns)
        if missing:
            raise DatasetFormatError(f"tracks table lacks columns {sorted(missing)}", path=str(path))
        tracks = tracks.sort_values([c for c in ("recording_id", "track_id", "t") if c in tracks.columns], kind="stable")
        rec = tracks["recording_id"].astype(str).to_numpy() if "recording_id" in tracks.columns else np.zeros(len(tracks), dtype=object)
        key = pd.factorize(pd.Series(rec).str.cat(tracks["track_id"].astype(str).to_numpy(), sep="/"), sort=False)[0]
        xy, k = _vehicle_sample(tracks, key, *offset)
        xys.append(xy)
        keys.append(k)
    else:
        base = 0
        for ref in find_recordings(path, fmt):
            rec = ref.read()
            fx, fy = frame_offset(rec.frame, frame)
            key = pd.factorize(rec.tracks["track_id"].to_numpy(), sort=False)[0] + base
            xy, k = _vehicle_sample(rec.tracks, key, fx + offset[0], fy + offset[1])
            base = int(key.max()) + 1 if len(key) else base
            xys.append(xy)
            keys.append(k)
    xy = np.vstack(xys) if xys else np.zeros((0, 2))
    if len(xy) == 0:
        raise DatasetFormatError("the recording holds no vehicle track to choose the scene by", path=str(path))
    return TrackSample(xy, np.concatenate(keys), source=path.name)
