"""`extract_labels`: every label table of a set of associated tracks on one scenario map, and
their files (`write_labels` / `read_labels`: events/precedence/gap/acc Parquet + counts.json)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from coopcli.fileio import atomic_write, atomic_write_text
from coopcli.labels.events import conflict_events, route_divergence
from coopcli.labels.precedence import precedence_labels
from coopcli.labels.samples import SampleParams, _empty_acc, _empty_gap, recording_samples
from coopcli.labels.tracks import SMOOTH_WINDOW, TracksError, prepare_tracks
from coopcli.map.scenario import ScenarioMap
from coopcli.scene.index import build_scene_index

TABLES = ("events", "precedence", "gap", "acc")
COUNTS_FILE = "counts.json"
INTERSECTION_KINDS = ("main_road", "right_before_left", "narrowing")  # resampled against "roundabout"


@dataclass(frozen=True)
class LabelParams:
    smooth_window: float = SMOOTH_WINDOW  # [s] see tracks.py
    samples: SampleParams = field(default_factory=SampleParams)

    def __post_init__(self) -> None:
        if not self.smooth_window > 0:
            raise ValueError("smooth_window must be > 0")


@dataclass(frozen=True)
class Labels:
    """events, precedence, gap, acc: DataFrames (columns in docs/labels.md); every gap and acc row
    carries `scene_kind`. counts: {scene_kind: {table: rows, ...}}."""

    events: pd.DataFrame
    precedence: pd.DataFrame
    gap: pd.DataFrame
    acc: pd.DataFrame
    counts: dict


def extract_labels(tracks: pd.DataFrame, scenario: ScenarioMap, params: LabelParams = LabelParams()) -> Labels:
    """All labels of associated tracks (see the module docstrings of coopcli.labels)."""
    tr = prepare_tracks(tracks, scenario, params.smooth_window)
    if tr.empty:
        raise TracksError("no track is associated with a route of the map (route_id all null)")
    events = conflict_events(tr, scenario)
    prec = precedence_labels(events, scenario)
    idx = build_scene_index(scenario)
    div = route_divergence(scenario)
    gaps, accs = [], []
    for _, g in tr.groupby("recording_id", sort=True):
        gs, ac = recording_samples(g, events, idx, params.samples, div)
        gaps.append(gs)
        accs.append(ac)
    gap = pd.concat(gaps, ignore_index=True) if gaps else _empty_gap()
    acc = pd.concat(accs, ignore_index=True) if accs else _empty_acc()
    kind = scenario.kind.value
    for df in (events, prec, gap, acc):
        df["scene_kind"] = kind
        df["map"] = scenario.name
    counts = {kind: {
        "recordings": int(tr["recording_id"].nunique()),
        "associated_tracks": int(tr.groupby(["recording_id", "track_id"]).ngroups),
        "events": len(events),
        "precedence": len(prec),
        "precedence_interacting": int(prec["interacting"].sum()) if len(prec) else 0,
        "precedence_censored": int(prec["censored"].sum()) if len(prec) else 0,
        "gap": len(gap),
        "gap_i_first": int(gap["i_first"].sum()) if len(gap) else 0,
        "acc": len(acc),
    }}
    return Labels(events, prec, gap, acc, counts)


def write_labels(labels: Labels, out_dir: Path) -> list[Path]:
    """The four Parquet tables and counts.json in out_dir, each written atomically."""
    out_dir = Path(out_dir)
    paths = []
    for name in TABLES:
        df: pd.DataFrame = getattr(labels, name)
        path = out_dir / f"{name}.parquet"
        atomic_write(path, lambda tmp, df=df: df.to_parquet(tmp, index=False))
        paths.append(path)
    atomic_write_text(out_dir / COUNTS_FILE, json.dumps(labels.counts, indent=2, sort_keys=True) + "\n")
    return [*paths, out_dir / COUNTS_FILE]


def read_labels(label_dir: Path, tables: tuple[str, ...] = TABLES) -> dict[str, pd.DataFrame]:
    """The tables of a labels folder; TracksError (a CoopError) when a file is missing or unreadable."""
    label_dir = Path(label_dir)
    out = {}
    for name in tables:
        path = label_dir / f"{name}.parquet"
        if not path.is_file():
            raise TracksError(f"no {path.name} here (expected the output of `coop extract-labels`)", path=str(label_dir))
        try:
            out[name] = pd.read_parquet(path)
        except Exception as e:  # pyarrow raises several types for a bad file
            raise TracksError(f"cannot read Parquet: {e}", path=str(path)) from None
    return out
