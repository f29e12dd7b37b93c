"""`coop import-map MAP --tracks FILE`: the scene is the site the recorded vehicles pass through.

The map is the generated roundabout-junction (a roundabout and a T-junction 150 m away) as Lanelet2;
recordings are coop's synthetic ones (`coop synth-dataset`) of either site, in two layouts and as
an imported tracks Parquet file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from coopcli.cli.main import app
from coopcli.map.generate import GenerateParams

ORIGIN = f"{GenerateParams().origin_lat},{GenerateParams().origin_lon}"
runner = CliRunner()


def coop(*args: str) -> str:
    res = runner.invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res.output


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("rj")
    coop("generate-map", "roundabout-junction", "-o", d / "rj.osm", "--format", "lanelet2")
    coop("import-map", d / "rj.osm", "--origin", ORIGIN, "-o", d / "ring.json")
    coop("import-map", d / "rj.osm", "--origin", ORIGIN, "--junction", "c2", "-o", d / "tee.json")
    for scene, fmt in (("tee", "interaction"), ("ring", "ind")):
        coop("synth-dataset", "--map", d / f"{scene}.json", "-o", d / f"rec-{scene}", "--format", fmt,
             "--minutes", "1", "--recording-minutes", "1", "--seed", "2")
    return d


def _scene(path: Path) -> dict:
    return json.loads(path.read_text())


def test_without_tracks_the_roundabout_beside_the_t_junction_is_the_scene(site: Path) -> None:
    m = _scene(site / "ring.json")
    assert m["kind"] == "roundabout" and m["source"]["scene"] == "roundabout"


@pytest.mark.parametrize("scene, expect", [("tee", "main_road"), ("ring", "roundabout")])
def test_recording_chooses_the_site(site: Path, scene: str, expect: str) -> None:
    rec = site / f"rec-{scene}"
    out = coop("import-map", site / "rj.osm", "--origin", ORIGIN, "--tracks", rec, "-o", site / f"chosen-{scene}.json")
    assert expect in out
    chosen, direct = _scene(site / f"chosen-{scene}.json"), _scene(site / f"{scene}.json")
    assert chosen["kind"] == direct["kind"] == expect
    assert [r["id"] for r in chosen["routes"]] == [r["id"] for r in direct["routes"]]
    assert chosen["source"]["options"]["tracks"] == rec.name


def test_imported_tracks_parquet_chooses_the_site(site: Path) -> None:
    coop("import-dataset", site / "rec-tee", "--map", site / "tee.json", "-o", site / "tee.parquet")
    coop("import-map", site / "rj.osm", "--origin", ORIGIN, "--tracks", site / "tee.parquet", "-o", site / "p.json")
    assert _scene(site / "p.json")["kind"] == "main_road"


def test_tracks_that_pass_no_junction_fail_with_one_line(site: Path, tmp_path: Path) -> None:
    import pandas as pd

    far = pd.read_parquet(site / "tee.parquet") if (site / "tee.parquet").exists() else None
    if far is None:
        coop("import-dataset", site / "rec-tee", "--map", site / "tee.json", "-o", site / "tee.parquet")
        far = pd.read_parquet(site / "tee.parquet")
    far["x"] += 5000.0
    far.to_parquet(tmp_path / "far.parquet", index=False)
    out = tmp_path / "far.json"
    res = subprocess.run([sys.executable, "-m", "coopcli.cli.main", "import-map", str(site / "rj.osm"), "--origin", ORIGIN,
                          "--tracks", str(tmp_path / "far.parquet"), "-o", str(out)], capture_output=True, text=True)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("coop: error:") and "passes through a junction" in lines[0]
    assert "R1 (roundabout)" in lines[0]
    assert not out.exists()


def test_a_recording_of_both_sites_gives_one_scene_around_both(site: Path, tmp_path: Path) -> None:
    import pandas as pd

    coop("import-dataset", site / "rec-ring", "--map", site / "ring.json", "-o", tmp_path / "ring.parquet")
    if not (site / "tee.parquet").exists():
        coop("import-dataset", site / "rec-tee", "--map", site / "tee.json", "-o", site / "tee.parquet")
    ring = pd.read_parquet(tmp_path / "ring.parquet")
    ring["recording_id"] = "ring-" + ring["recording_id"].astype(str)
    pd.concat([pd.read_parquet(site / "tee.parquet"), ring]).to_parquet(tmp_path / "both.parquet", index=False)
    coop("import-map", site / "rj.osm", "--origin", ORIGIN, "--tracks", tmp_path / "both.parquet", "-o", tmp_path / "both.json")
    m = _scene(tmp_path / "both.json")
    assert m["source"]["scene"] == "R1 + junction c2" and m["kind"] == "roundabout"
    ring_only, tee_only = _scene(site / "ring.json"), _scene(site / "tee.json")
    assert len(m["entries"]) > max(len(ring_only["entries"]), len(tee_only["entries"])) - 1
    assert len(m["conflict_zones"]) >= len(ring_only["conflict_zones"]) + len(tee_only["conflict_zones"])


@pytest.mark.parametrize("args, says", [
    (["generate-map", "main-road", "--format", "bogus"], "--format: 'bogus' is not one of"),
    (["import-map", "MAP", "--origin", ORIGIN, "--tracks", "missing.csv"], "missing.csv"),
])
def test_bad_format_or_tracks_is_one_error_line(site: Path, tmp_path: Path, args: list[str], says: str) -> None:
    out = tmp_path / "out.file"
    args = [str(site / "rj.osm") if a == "MAP" else str(tmp_path / a) if a == "missing.csv" else a for a in args]
    res = subprocess.run([sys.executable, "-m", "coopcli.cli.main", *args, "-o", str(out)], capture_output=True, text=True)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("coop: error:") and says in lines[0]
    assert not out.exists()
