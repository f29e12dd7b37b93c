"""The files label extraction and training read: associated tracks tables (Parquet, from `coop
import-dataset`) and labels folders (from `coop extract-labels`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from coopcli.labels.tracks import TracksError, prepare_tracks
from coopcli.map.scenario import ScenarioMap


def read_tracks_tables(paths: Sequence[Path]) -> pd.DataFrame:
    """The tracks tables at `paths`, concatenated; TracksError naming the file that is missing or
    not a Parquet table."""
    frames = []
    for p in paths:
        if not p.is_file():
            raise TracksError("no such file", path=str(p))
        try:
            frames.append(pd.read_parquet(p))
        except Exception as e:  # pyarrow raises several types for a bad file
            raise TracksError(f"cannot read Parquet tracks table: {e}", path=str(p)) from None
    return pd.concat(frames, ignore_index=True)


def blame_tracks_file(error: TracksError, paths: Sequence[Path], scenario: ScenarioMap) -> TracksError:
    """`error` (raised on the tables of `paths` together, naming no file) with the file it comes from:
    the first table that fails the same check alone, or, when each passes alone, all of them (they
    clash with each other, e.g. one recording in two files)."""
    if error.path is not None:
        return error
    if len(paths) == 1:
        return TracksError(error.message, path=str(paths[0]), where=error.where)
    for p in paths:
        try:
            prepare_tracks(pd.read_parquet(p), scenario)
        except TracksError as e:
            return TracksError(e.message, path=str(p), where=e.where)
    clash = ("the files overlap (the same recording in two of them?): pass each recording once"
             if "duplicate" in error.message else error.message)
    return TracksError(clash, path=", ".join(str(p) for p in paths), where=error.where)


def label_folders(paths: Sequence[Path]) -> list[Path]:
    """Labels folders from a list of paths: a folder with gap.parquet is one; any other folder stands
    for every labels folder below it (sorted), so `coop train gap labels/` trains on all maps."""
    from coopcli.models.train_mlp import TrainingError

    out: list[Path] = []
    for p in paths:
        if (p / "gap.parquet").is_file() or not p.is_dir():
            out.append(p)
            continue
        found = sorted(q.parent for q in p.rglob("gap.parquet"))
        if not found:
            raise TrainingError("no labels folder (with gap.parquet) here or below", path=str(p))
        out.extend(found)
    return out
