"""`coop import-map` on maps that read but give no usable scene: one line naming the file and why.

- a signalized junction (OpenDRIVE dynamic signals or a junction controller) is refused by name,
  not imported as `right_before_left` / `main_road` as if its traffic lights were not there;
- an OpenDRIVE file without roads says so, with or without `--center` (was a ValueError traceback
  with `--center`, and the hint "choose a scene" without).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from coopcli.map.importer import ImportOptions, import_map, read_network
from coopcli.map.scene_select import junction_sites
from tests.conftest import REPO, SHARED_MAPS

RBL = REPO / "maps" / "right-before-left.xodr"
ARMS = ("1", "2", "3", "4")  # the incoming roads of right-before-left.xodr (junction 1000)


def coop(*args, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)


def one_error_line(res: subprocess.CompletedProcess[str], *fragments: str) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("coop: error: "), res.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def with_traffic_lights(text: str) -> str:
    """right-before-left.xodr with a traffic light (dynamic signal) at the start of every arm."""
    for rid in ARMS:
        text = re.sub(
            rf'(<road [^>]*id="{rid}" junction="-1"[^>]*>)',
            rf'\1<signals><signal s="0" t="-3" id="5{rid}" dynamic="yes" orientation="none" type="1000001" country="DE"/></signals>',
            text,
            count=1,
        )
    return text


def with_junction_controller(text: str) -> str:
    """right-before-left.xodr whose junction names a signal controller (and no signal at all)."""
    text = re.sub(r'(<junction [^>]*id="1000"[^>]*>)', r'\1<controller id="9" type="0"/>', text, count=1)
    return text.replace("</OpenDRIVE>", '<controller id="9" name="lights"/></OpenDRIVE>')


@pytest.mark.parametrize("edit", [with_traffic_lights, with_junction_controller], ids=["dynamic signals", "junction controller"])
def test_signalized_opendrive_junction_is_refused_by_name(tmp_path, edit):
    src = tmp_path / "lights.xodr"
    src.write_text(edit(RBL.read_text()))
    assert src.read_text() != RBL.read_text()
    res = coop("import-map", src, "-o", tmp_path / "scene.json", cwd=tmp_path)
    line = one_error_line(res, "lights.xodr", "is signalized", "unsignalized")
    assert ("signal 51" in line) if edit is with_traffic_lights else ("controller 9 of junction 1000" in line)
    assert not (tmp_path / "scene.json").exists()


def test_the_unsignalized_map_still_imports():
    assert import_map(RBL).kind.value == "right_before_left"


def test_a_crosswalk_marking_is_not_a_traffic_light(tmp_path):
    """Type 1000003 with dynamic="no" (esmini's crosswalk marking) is a road marking."""
    text = with_traffic_lights(RBL.read_text()).replace('dynamic="yes"', 'dynamic="no"').replace('type="1000001"', 'type="1000003"')
    src = tmp_path / "marked.xodr"
    src.write_text(text)
    assert import_map(src).kind.value == "right_before_left"


@pytest.mark.skipif(not (SHARED_MAPS / "opendrive/esmini/multi_intersections.xodr").is_file(), reason="shared maps not present")
def test_real_signalized_map_lists_its_junctions_as_signalized():
    path = SHARED_MAPS / "opendrive/esmini/multi_intersections.xodr"
    sites = junction_sites(read_network(path, ImportOptions()))
    assert {s.kind for s in sites} == {"signalized junction"} and len(sites) == 5
    with pytest.raises(Exception, match="junction 146.* is signalized"):
        import_map(path, ImportOptions(junction="146"))  # came out main_road before


EMPTY = '<?xml version="1.0"?>\n<OpenDRIVE><header revMajor="1" revMinor="6"/></OpenDRIVE>\n'


@pytest.mark.parametrize("options", [(), ("--center", "0,0"), ("--junction", "1")], ids=["no choice", "center", "junction"])
def test_opendrive_without_roads_says_so(tmp_path, options):
    src = tmp_path / "empty.xodr"
    src.write_text(EMPTY)
    res = coop("import-map", src, "-o", tmp_path / "scene.json", *options, cwd=tmp_path)
    line = one_error_line(res, "empty.xodr", "has no roads")
    assert "choose" not in line
    assert not (tmp_path / "scene.json").exists()


@pytest.mark.skipif(not (SHARED_MAPS / "lanelet2/mapping_example.osm").is_file(), reason="shared maps not present")
def test_signalized_junction_of_the_lanelet2_example_is_refused(tmp_path):
    """Junction c1 of the Lanelet2 example map has traffic_light elements (it came out main_road)."""
    path = SHARED_MAPS / "lanelet2/mapping_example.osm"
    res = coop("import-map", path, "--origin", "49.0,8.4", "-o", tmp_path / "scene.json", cwd=tmp_path)
    one_error_line(res, "mapping_example.osm", "c1 (signalized junction)", "c6 (junction)")
    res = coop("import-map", path, "--origin", "49.0,8.4", "--junction", "c1", "-o", tmp_path / "scene.json", cwd=tmp_path)
    one_error_line(res, "mapping_example.osm", "junction c1) is signalized", "traffic_light 45218")
    assert not (tmp_path / "scene.json").exists()
