"""Format detection by content, folders of recordings, selections."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from coopcli.datasets.detect import DatasetFormat, find_recordings, parse_selection
from coopcli.datasets.errors import DatasetFormatError
from coopcli.datasets.writers import write_ind, write_interaction, write_opendd
from tests.datasets.helpers import IND_SAMPLE, INTERACTION_SAMPLE, OPENDD_SAMPLE, random_tracks


def test_samples_detected():
    # every sample holds 3 recordings, so the README's workflow (training splits by recording) runs on it
    refs = find_recordings(IND_SAMPLE.parent)
    assert [r.format for r in refs] == [DatasetFormat.IND] * 3 and [r.recording_id for r in refs] == ["00", "01", "02"]
    refs = find_recordings(OPENDD_SAMPLE)
    assert [r.format for r in refs] == [DatasetFormat.OPENDD] * 3 and [r.recording_id for r in refs] == ["rdb1_1", "rdb1_2", "rdb1_3"]
    refs = find_recordings(INTERACTION_SAMPLE.parents[2])
    assert [r.format for r in refs] == [DatasetFormat.INTERACTION] * 3
    assert [r.recording_id for r in refs] == ["T_JUNCTION/000", "T_JUNCTION/001", "T_JUNCTION/002"]
    # Any file of a levelX recording stands for the recording; the pedestrian file for its vehicle file.
    assert find_recordings(IND_SAMPLE / "00_recordingMeta.csv")[0].path == IND_SAMPLE / "00_tracks.csv"
    assert find_recordings(INTERACTION_SAMPLE.with_name("pedestrian_tracks_000.csv"))[0].path == INTERACTION_SAMPLE


def test_detection_by_content_not_name(tmp_path):
    shutil.copy(OPENDD_SAMPLE, tmp_path / "renamed.db")
    assert find_recordings(tmp_path / "renamed.db")[0].format is DatasetFormat.OPENDD
    shutil.copy(INTERACTION_SAMPLE, tmp_path / "whatever.csv")
    assert find_recordings(tmp_path / "whatever.csv")[0].format is DatasetFormat.INTERACTION
    (tmp_path / "vehicle_tracks_001.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(DatasetFormatError, match="no recording found"):
        find_recordings(tmp_path / "vehicle_tracks_001.csv")
    (tmp_path / "fake.sqlite").write_bytes(b"not a database at all")
    with pytest.raises(DatasetFormatError, match="no recording found"):
        find_recordings(tmp_path / "fake.sqlite")


def test_folder_of_recordings_and_selection(tmp_path):
    rng = np.random.default_rng(0)
    for k in (5, 7, 9, 12, 17, 18):
        write_ind(random_tracks(rng, f"{k:02d}", 25.0), tmp_path / "data", k)
    assert [r.recording_id for r in find_recordings(tmp_path)] == ["05", "07", "09", "12", "17", "18"]
    assert [r.recording_id for r in find_recordings(tmp_path, selection="07-17")] == ["07", "09", "12", "17"]
    assert [r.recording_id for r in find_recordings(tmp_path, "ind", "07,09")] == ["07", "09"]
    with pytest.raises(DatasetFormatError, match="no recording matches"):
        find_recordings(tmp_path, selection="30-32")
    with pytest.raises(DatasetFormatError, match="no opendd recording"):
        find_recordings(tmp_path, "opendd")
    with pytest.raises(DatasetFormatError, match="unknown format"):
        find_recordings(tmp_path, "highD")


def test_opendd_selection_and_mixed_folder(tmp_path):
    rng = np.random.default_rng(1)
    write_opendd({f"rdb4_{k}": random_tracks(rng, f"rdb4_{k}", 29.97) for k in (1, 2, 3)}, tmp_path / "trajectories_rdb4_v3.sqlite")
    assert [r.recording_id for r in find_recordings(tmp_path, selection="2-3")] == ["rdb4_2", "rdb4_3"]
    assert [r.recording_id for r in find_recordings(tmp_path, selection="rdb4_1")] == ["rdb4_1"]
    write_interaction(random_tracks(rng, "X/000", 10.0, classes=None, vru_base=1_000_000), tmp_path / "X" / "vehicle_tracks_000.csv")
    with pytest.raises(DatasetFormatError, match="several formats"):
        find_recordings(tmp_path)
    assert [r.format for r in find_recordings(tmp_path, "interaction")] == [DatasetFormat.INTERACTION]


def test_parse_selection():
    s = parse_selection("07-09, 12,rdb1_3")
    assert s.numbers == {7, 8, 9, 12} and s.names == {"rdb1_3"}
    for bad in ("9-7", "1,,2", ""):
        with pytest.raises(ValueError):
            parse_selection(bad)


def test_missing_path(tmp_path):
    with pytest.raises(DatasetFormatError, match="no such file"):
        find_recordings(tmp_path / "nope")
