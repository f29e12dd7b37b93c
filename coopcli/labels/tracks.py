"""Checking and smoothing associated tracks (the input of every label rule).

Input: the canonical tracks table (FORMATS.md) plus `route_id` (str, null for unassociated
tracks and VRUs), `s` [m] (vehicle centre along that route) and `lateral` [m], as written by
`coop import-dataset`. Rows without a route are dropped (VRUs and unassociated vehicles take no
part in the labels); a track must keep one route for its whole life.

Smoothing (light, so that the 25-30 Hz drone positions give clean line crossings and
accelerations without shifting them in time):
* s and v: centred moving average over `smooth_window` = 0.4 s (about 10 samples at 25 Hz;
  the detector noise of inD/openDD positions is ~0.1 m, centred so crossings are not delayed);
* s is then made non-decreasing along the track (vehicles do not reverse in these scenes, and a
  line is crossed once);
* a: central difference of the smoothed v over time (the datasets' own `a` columns differ in
  meaning: inD gives lon/lat components, openDD a magnitude; the derivative of v is along the route).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.errors import CoopError
from coopcli.map.scenario import ScenarioMap

REQUIRED = ("recording_id", "track_id", "t", "v", "length", "width", "route_id", "s")
SMOOTH_WINDOW = 0.4  # [s] centred moving average of s and v


class TracksError(CoopError):
    """A tracks table that cannot be labelled (missing columns, unknown routes, bad values)."""


def read_tracks_tables(paths: Sequence[Path], scenario: ScenarioMap | None = None) -> pd.DataFrame:
    """The associated tracks tables (Parquet, from `coop import-dataset`) in `paths`, concatenated.

    Each file is checked on its own, so an error names it: readable, with the columns REQUIRED, at
    least one row associated with a route (of `scenario`, when given), no duplicate (recording,
    track, t) key, and no recording that another of the files holds as well (their rows would collide).
    """
    frames: list[pd.DataFrame] = []
    owner: dict[str, Path] = {}
    for p in map(Path, paths):
        if not p.is_file():
            raise TracksError("no such file", path=str(p))
        try:
            df = pd.read_parquet(p)
        except Exception as e:  # pyarrow raises several types for a bad file
            raise TracksError(f"cannot read Parquet tracks table: {' '.join(str(e).split())}", path=str(p)) from None
        missing = [c for c in REQUIRED if c not in df.columns]
        if missing:
            raise TracksError(f"lacks column(s) {', '.join(missing)} (write it with `coop import-dataset ... --map MAP`)", path=str(p))
        if df.empty:
            raise TracksError("the tracks table has no rows (its import read no vehicle)", path=str(p))
        routes = df["route_id"].dropna().astype(str)
        if routes.empty:
            raise TracksError("no vehicle in this table is associated with a route of the map (route_id all null)", path=str(p))
        if scenario is not None:
            unknown = sorted(set(routes) - set(scenario.route_index()))
            if unknown:
                raise TracksError(
                    f"route id(s) {', '.join(unknown[:5])} are not routes of map {scenario.name}: the table was "
                    "imported with another map (pass that one with --map)",
                    path=str(p),
                )
        dup = df.duplicated(["recording_id", "track_id", "t"])
        if dup.any():
            row = df[dup].iloc[0]
            raise TracksError(
                f"{int(dup.sum())} duplicate (recording_id, track_id, t) rows, first: recording {row['recording_id']}, track "
                f"{row['track_id']}, t = {float(row['t']):g} s (tables joined by hand?): write it again with `coop import-dataset`",
                path=str(p),
            )
        recordings = sorted(set(df["recording_id"].astype(str)))
        clash = [r for r in recordings if r in owner]
        if clash:
            other = owner[clash[0]]
            raise TracksError(
                f"recording(s) {', '.join(clash[:5])} are in {other} too (the same recording imported twice, or two "
                "datasets that number their recordings alike): give each recording once, or run one command per file "
                f"(e.g. `coop extract-labels {p} --map MAP -o labels/{p.stem}`; `coop train` takes several labels folders)",
                path=str(p),
            )
        owner.update(dict.fromkeys(recordings, p))
        frames.append(df)
    if not frames:
        raise TracksError("no tracks table given")
    return pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]


def prepare_tracks(tracks: pd.DataFrame, scenario: ScenarioMap, smooth_window: float = SMOOTH_WINDOW) -> pd.DataFrame:
    """Associated rows only (columns REQUIRED, and x, y when present), sorted by (recording, track,
    t), with route index `route` and the smoothed `s_f` [m], `v_f` [m/s], `a_f` [m/s^2]. Raises TracksError on bad input."""
    missing = [c for c in REQUIRED if c not in tracks.columns]
    if missing:
        raise TracksError(f"tracks table lacks column(s) {', '.join(missing)} (run `coop import-dataset` with a map)")
    keep = list(REQUIRED) + [c for c in ("x", "y") if c in tracks.columns]
    df = tracks.loc[tracks["route_id"].notna(), keep].copy()
    if df.empty:
        raise TracksError("no track is associated with a route of the map (route_id all null)")
    df["recording_id"] = df["recording_id"].astype(str)
    df["track_id"] = df["track_id"].astype(str)
    df["route_id"] = df["route_id"].astype(str)
    rid = scenario.route_index()
    unknown = sorted(set(df["route_id"]) - set(rid))
    if unknown:
        raise TracksError(f"route id(s) not in map {scenario.name}: {', '.join(unknown[:5])}")
    for c in ("t", "s", "v", "length", "width"):
        df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
        if not np.all(np.isfinite(df[c].to_numpy())):
            raise TracksError(f"column {c} has missing or non-finite values on associated rows")
    if np.any(df["length"].to_numpy() <= 0) or np.any(df["width"].to_numpy() <= 0):
        raise TracksError("length and width must be > 0")
    df = df.sort_values(["recording_id", "track_id", "t"], kind="stable").reset_index(drop=True)
    if df.duplicated(["recording_id", "track_id", "t"]).any():
        raise TracksError("duplicate (recording_id, track_id, t) rows")
    if (df.groupby(["recording_id", "track_id"])["route_id"].nunique() > 1).any():
        raise TracksError("a track changes its route_id; associate one route per track")
    df["route"] = df["route_id"].map(rid).astype(np.intp)
    g = df.groupby(["recording_id", "track_id"], sort=False)
    dt = float(np.nanmedian(g["t"].diff().to_numpy())) if len(df) > 1 else 0.1
    w = max(int(round(smooth_window / max(dt, 1e-3))), 1)
    w += (w + 1) % 2  # odd: centred
    df["s_f"] = g["s"].transform(lambda x: x.rolling(w, center=True, min_periods=1).mean().cummax())
    df["v_f"] = g["v"].transform(lambda x: x.rolling(w, center=True, min_periods=1).mean()).clip(lower=0.0)
    df["a_f"] = _gradient(df, g)
    return df


def _gradient(df: pd.DataFrame, g) -> pd.Series:
    """dv/dt by central differences within each track (one-sided at the ends, 0 for one sample)."""
    v, t = df["v_f"].to_numpy(), df["t"].to_numpy()
    key = g.ngroup().to_numpy()
    prev = np.r_[0, np.arange(len(df) - 1)]
    nxt = np.r_[np.arange(1, len(df)), len(df) - 1]
    prev = np.where(key[prev] == key, prev, np.arange(len(df)))
    nxt = np.where(key[nxt] == key, nxt, np.arange(len(df)))
    dt = t[nxt] - t[prev]
    return pd.Series(np.where(dt > 0, (v[nxt] - v[prev]) / np.where(dt > 0, dt, 1.0), 0.0), index=df.index)
