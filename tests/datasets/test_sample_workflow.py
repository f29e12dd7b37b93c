"""The README's workflow end to end on a shipped sample, and the messages where it used to dead-end.

import-dataset -> extract-labels -> train gap / acc -> evaluate-prediction on the INTERACTION sample
(3 recordings; with one, `coop train` stopped at "need samples from at least 2 recordings"). The
mistakes users made on the way get one line that names the file and says what to do.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from tests.datasets.helpers import INTERACTION_SAMPLE, MAPS, REPO
from tests.conftest import one_error_line

SAMPLE = INTERACTION_SAMPLE.parents[2]  # datasets/interaction-t-junction
MAP = MAPS / "t-junction.json"


def coop(*args, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=600)


def ok(res: subprocess.CompletedProcess[str]) -> str:
    assert res.returncode == 0, (res.returncode, res.stdout, res.stderr)
    return res.stdout


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """The sample imported (all recordings, and recording 000 alone) and its labels extracted."""
    d = tmp_path_factory.mktemp("workflow")
    ok(coop("import-dataset", SAMPLE, "--map", MAP, "-o", d / "tracks.parquet", cwd=REPO))
    ok(coop("extract-labels", d / "tracks.parquet", "--map", MAP, "-o", d / "labels", cwd=REPO))
    ok(coop("import-dataset", SAMPLE, "--map", MAP, "--recordings", "0", "-o", d / "one.parquet", cwd=REPO))
    ok(coop("extract-labels", d / "one.parquet", "--map", MAP, "-o", d / "labels-one", cwd=REPO))
    return d


def test_readme_workflow_runs_on_the_shipped_sample(work):
    labels = json.loads((work / "labels" / "counts.json").read_text())["main_road"]
    assert labels["recordings"] == 3 and labels["gap"] > 100 and labels["gap_i_first"] > 0
    out = ok(coop("train", "gap", work / "labels", "-o", work / "models" / "gap", "--epochs", "3", cwd=REPO))
    assert "MLP_gap" in out and "validation accuracy" in out
    out = ok(coop("train", "acc", work / "labels", "-o", work / "models" / "acc", "--epochs", "3", cwd=REPO))
    assert "MLP_acc" in out
    out = ok(coop("evaluate-prediction", "--tracks", work / "tracks.parquet", "--map", MAP, "--models", work / "models",
                  "--horizon", "4", "-o", work / "eval", cwd=REPO))
    assert "learned: RMSE" in out and "gap acceptance: MLP_gap" in out
    summary = json.loads((work / "eval" / "summary.json").read_text())
    assert summary["learned"]["gap_samples"] > 0


def test_training_on_one_recording_says_what_to_do(work):
    res = coop("train", "gap", work / "labels-one", "-o", work / "m1", "--epochs", "2", cwd=REPO)
    one_error_line(res, "labels-one", "one recording (T_JUNCTION/000", "at least 2", "import more recordings", "more labels folders")
    assert not (work / "m1").exists()


def test_one_recording_in_two_tables_names_both_files_and_the_fix(work, tmp_path):
    res = coop("extract-labels", work / "tracks.parquet", work / "one.parquet", "--map", MAP, "-o", tmp_path / "l", cwd=REPO)
    one_error_line(res, "one.parquet", "T_JUNCTION/000", "tracks.parquet", "give each recording once", "one command per file")
    assert not (tmp_path / "l").exists()


def test_duplicate_rows_in_one_table_name_the_file(work, tmp_path):
    doubled = tmp_path / "doubled.parquet"
    one = pd.read_parquet(work / "one.parquet")
    pd.concat([one, one.iloc[:3]], ignore_index=True).to_parquet(doubled)
    res = coop("extract-labels", doubled, "--map", MAP, "-o", tmp_path / "l", cwd=REPO)
    one_error_line(res, "doubled.parquet", "3 duplicate (recording_id, track_id, t) rows", "recording T_JUNCTION/000", "coop import-dataset")


def test_tracks_of_another_map_name_the_file(work, tmp_path):
    res = coop("extract-labels", work / "tracks.parquet", "--map", MAPS / "main-road.json", "-o", tmp_path / "l", cwd=REPO)
    one_error_line(res, "tracks.parquet", "not routes of map main-road", "--map")


def test_empty_tracks_table_names_the_file(work, tmp_path):
    empty = tmp_path / "empty.parquet"
    pd.read_parquet(work / "one.parquet").iloc[:0].to_parquet(empty)
    res = coop("extract-labels", empty, "--map", MAP, "-o", tmp_path / "l", cwd=REPO)
    one_error_line(res, "empty.parquet", "no rows")
    res = coop("evaluate-prediction", "--tracks", empty, "--map", MAP, "-o", tmp_path / "e", cwd=REPO)
    one_error_line(res, "empty.parquet", "no rows")


def test_labels_without_samples_name_the_folder(work, tmp_path):
    folder = tmp_path / "labels-empty"
    shutil.copytree(work / "labels-one", folder)
    for table in ("gap", "acc"):
        pd.read_parquet(folder / f"{table}.parquet").iloc[:0].to_parquet(folder / f"{table}.parquet")
    res = coop("train", "gap", folder, "-o", tmp_path / "m", "--epochs", "2", cwd=REPO)
    one_error_line(res, "labels-empty", "no gap-acceptance samples", "gap.parquet")
    res = coop("train", "acc", folder, "-o", tmp_path / "m", "--epochs", "2", cwd=REPO)
    one_error_line(res, "labels-empty", "no acceleration samples")


def test_urgency_data_without_rows_names_the_folder(tmp_path):
    from coopcli.experiments.urgency_data import COLUMNS

    folder = tmp_path / "urgency"
    folder.mkdir()
    pd.DataFrame({c: pd.Series(dtype=float) for c in COLUMNS}).to_parquet(folder / "part-00000.parquet")
    res = coop("train", "urgency", folder, "-o", tmp_path / "m", "--epochs", "2", cwd=tmp_path)
    one_error_line(res, "urgency", "has no rows")
    (folder / "part-00000.parquet").write_text("not parquet\n")
    res = coop("train", "urgency", folder, "-o", tmp_path / "m", "--epochs", "2", cwd=tmp_path)
    one_error_line(res, "part-00000.parquet", "cannot read Parquet")
