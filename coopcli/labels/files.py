"""The labels folders that training reads (from `coop extract-labels`); tracks tables are read by
`coopcli.labels.tracks.read_tracks_tables`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from coopcli.errors import CoopError


class LabelsFolderError(CoopError):
    """A path given as labels that holds no labels folder."""


def label_folders(paths: Sequence[Path]) -> list[Path]:
    """Labels folders from a list of paths: a folder with gap.parquet is one; any other folder stands
    for every labels folder below it (sorted), so `coop train gap labels/` trains on all maps."""
    out: list[Path] = []
    for p in paths:
        if (p / "gap.parquet").is_file() or not p.is_dir():
            out.append(p)
            continue
        found = sorted(q.parent for q in p.rglob("gap.parquet"))
        if not found:
            raise LabelsFolderError("no labels folder (with gap.parquet) here or below", path=str(p))
        out.extend(found)
    return out
