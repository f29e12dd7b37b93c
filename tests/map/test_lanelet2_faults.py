"""Lanelet2 files with the load errors of hand-drawn maps: repaired or dropped, named, never a crash.

Before the repair pass, lanelet2 loaded a lanelet without a right border with an empty border and
its RoutingGraph died with a segmentation fault (exit 139). The CLI runs in a subprocess here, so a
crash fails the test instead of ending pytest.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from coopcli.map.lanelet2_repair import repair_osm, residual_repairs
from tests.conftest import REPO, one_error_line
from tests.map.lanelet2_files import FAULTY, ORIGIN, SPLIT, junction_osm

ORIGIN_ARG = f"{ORIGIN[0]},{ORIGIN[1]}"


def coop(*args, cwd: Path, code: str | None = None) -> subprocess.CompletedProcess[str]:
    """`coop ARGS` in a fresh interpreter (`code` runs first, e.g. to break lanelet2 on purpose)."""
    prelude = f"{code}\n" if code else ""
    script = prelude + "import sys\nfrom coopcli.cli.main import main\nsys.argv = ['coop', *sys.argv[1:]]\nmain()\n"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def clean_scene(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("clean")
    (tmp / "junction.osm").write_text(junction_osm())
    res = coop("import-map", "junction.osm", "--origin", ORIGIN_ARG, "-o", "scene.json", cwd=tmp)
    assert res.returncode == 0, res.stderr
    assert "fault" not in res.stdout
    return json.loads((tmp / "scene.json").read_text())


# fault -> what the import summary says about it
FAULTS = {
    "no_right_border": f"lanelet {FAULTY}: dropped: no right border",
    "no_left_border": f"lanelet {FAULTY}: dropped: no left border",
    "two_left_borders": f"lanelet {FAULTY}: dropped: 2 left borders",
    "missing_way": f"lanelet {FAULTY}: dropped: its right border way 999999, which is not in the file",
    "deleted_way": f"lanelet {FAULTY}: dropped: its right border way",
    "no_border_nodes": f"lanelet {FAULTY}: dropped: its right border way",
    "missing_node": "repaired: dropped a reference to a missing node",
    "split_left_border": f"lanelet {SPLIT}: repaired: its left border of 2 ways",
    "missing_regulatory_element": f"lanelet {SPLIT}: repaired: dropped its regulatory_element member relation 888888",
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_faulty_lanelet2_map_imports_and_names_the_fault(tmp_path, clean_scene, fault):
    (tmp_path / "site.osm").write_text(junction_osm((fault,)))
    res = coop("import-map", "site.osm", "--origin", ORIGIN_ARG, "-o", "scene.json", cwd=tmp_path)
    assert res.returncode == 0, (res.returncode, res.stderr)  # was 139 (segmentation fault) for the dropping faults
    assert "map fault" in res.stdout and FAULTS[fault] in res.stdout, res.stdout
    scene = json.loads((tmp_path / "scene.json").read_text())
    assert any(FAULTS[fault] in r for r in scene["source"]["repairs"])
    # the fault lies off the junction or was repaired: the scene is the clean map's
    assert [r["id"] for r in scene["routes"]] == [r["id"] for r in clean_scene["routes"]]
    assert len(scene["conflict_zones"]) == len(clean_scene["conflict_zones"])
    assert "repairs" not in clean_scene["source"]


def test_several_faults_at_once_are_all_named(tmp_path):
    (tmp_path / "site.osm").write_text(junction_osm(("no_right_border", "split_left_border", "missing_regulatory_element")))
    res = coop("import-map", "site.osm", "--origin", ORIGIN_ARG, "-o", "scene.json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "3 map faults worked around" in res.stdout
    assert len(json.loads((tmp_path / "scene.json").read_text())["source"]["repairs"]) == 3


def test_a_crash_inside_lanelet2_is_one_error_line(tmp_path):
    """Whatever fault is left, a crash of the C++ layer is an error of coop, not the end of it."""
    (tmp_path / "site.osm").write_text(junction_osm())
    crash = textwrap.dedent(
        """
        import os, signal, lanelet2
        lanelet2.routing.RoutingGraph = lambda *args: os.kill(os.getpid(), signal.SIGSEGV)
        """
    )
    res = coop("import-map", "site.osm", "--origin", ORIGIN_ARG, "-o", "scene.json", cwd=tmp_path, code=crash)
    one_error_line(res, "site.osm", "lanelet2 crashed with a segmentation fault (SIGSEGV)")
    assert not (tmp_path / "scene.json").exists()


def test_signalized_lanelet2_junction_is_refused_by_name(tmp_path):
    (tmp_path / "site.osm").write_text(junction_osm(("traffic_light",)))
    res = coop("import-map", "site.osm", "--origin", ORIGIN_ARG, "-o", "scene.json", cwd=tmp_path)
    one_error_line(res, "site.osm", "is signalized", "traffic_light 2000", "unsignalized")
    assert not (tmp_path / "scene.json").exists()


# --- the repair pass on its own (plain Python, no lanelet2) ----------------------------------------


def _osm(body: str) -> bytes:
    return f"<?xml version='1.0'?><osm version='0.6'>{body}</osm>".encode()


NODES = "".join(f"<node id='{i}' lat='49.0' lon='{8.4 + i * 1e-4}'/>" for i in range(1, 8))
LANELET = "<tag k='type' v='lanelet'/><tag k='subtype' v='road'/>"


def test_border_pieces_drawn_either_way_are_joined_in_order():
    # left border 1-2-3-4 drawn as ways 3->4, 2->1 (reversed) and 2->3
    body = NODES + (
        "<way id='11'><nd ref='3'/><nd ref='4'/></way><way id='12'><nd ref='2'/><nd ref='1'/></way>"
        "<way id='13'><nd ref='2'/><nd ref='3'/></way><way id='14'><nd ref='5'/><nd ref='6'/></way>"
        f"<relation id='20'><member type='way' ref='11' role='left'/><member type='way' ref='12' role='left'/>"
        f"<member type='way' ref='13' role='left'/><member type='way' ref='14' role='right'/>{LANELET}</relation>"
    )
    checked = repair_osm(_osm(body))
    assert [str(r) for r in checked.repairs] == ["lanelet 20: repaired: its left border of 3 ways (11, 12, 13) joined into way 21"]
    text = checked.data.decode()
    assert "<way id=\"21\" version=\"1\"><nd ref=\"1\" /><nd ref=\"2\" /><nd ref=\"3\" /><nd ref=\"4\" /></way>" in text.replace("\n", "")
    # a second pass over the repaired file finds nothing left to do
    again = repair_osm(checked.data)
    assert again.repairs == () and again.data is None


def test_a_dropped_lanelet_is_removed_from_the_rules_that_name_it():
    body = NODES + (
        "<way id='11'><nd ref='1'/><nd ref='2'/></way><way id='12'><nd ref='3'/><nd ref='4'/></way>"
        f"<relation id='20'><member type='way' ref='11' role='left'/>{LANELET}</relation>"
        f"<relation id='21'><member type='way' ref='11' role='left'/><member type='way' ref='12' role='right'/>{LANELET}</relation>"
        "<relation id='30'><member type='relation' ref='20' role='yield'/><member type='relation' ref='21' role='right_of_way'/>"
        "<tag k='type' v='regulatory_element'/><tag k='subtype' v='right_of_way'/></relation>"
    )
    checked = repair_osm(_osm(body))
    assert [str(r) for r in checked.repairs] == [
        "lanelet 20: dropped: no right border",
        "regulatory element 30: repaired: dropped its yield member relation 20, which was dropped",
    ]
    assert "id=\"20\"" not in checked.data.decode()


def test_a_clean_file_is_left_alone_and_lanelet2_errors_are_named():
    body = NODES + "<way id='11'><nd ref='1'/><nd ref='2'/></way><way id='12'><nd ref='3'/><nd ref='4'/></way>" + (
        f"<relation id='20'><member type='way' ref='11' role='left'/><member type='way' ref='12' role='right'/>{LANELET}</relation>"
    )
    checked = repair_osm(_osm(body))
    assert checked.data is None and checked.repairs == ()
    errors = ["Errors ocurred while parsing Lanelet Map:", "\t- Error parsing primitive 20: Failed to get id 12 from map"]
    assert [str(r) for r in residual_repairs(errors, checked.names)] == [
        "lanelet 20: load error: lost its reference to way 12, which lanelet2 could not load"
    ]


def test_nodes_without_position_and_deleted_elements_do_not_exist():
    body = NODES + "<node id='9' lon='8.4'/>" + (
        "<way id='11'><nd ref='1'/><nd ref='9'/><nd ref='2'/></way><way id='12' action='delete'><nd ref='3'/><nd ref='4'/></way>"
        f"<relation id='20'><member type='way' ref='11' role='left'/><member type='way' ref='12' role='right'/>{LANELET}</relation>"
    )
    checked = repair_osm(_osm(body))
    assert [str(r) for r in checked.repairs] == [
        "node 9: dropped: no valid lat/lon",
        "way 11: repaired: dropped a reference to a missing node (9)",
        "lanelet 20: dropped: its right border way 12, which is marked deleted",
    ]


def test_a_lanelet_whose_borders_are_one_line_is_dropped():
    body = NODES + "<way id='11'><nd ref='1'/><nd ref='2'/></way><way id='12'><nd ref='2'/><nd ref='1'/></way>" + (
        f"<relation id='20'><member type='way' ref='11' role='left'/><member type='way' ref='12' role='right'/>{LANELET}</relation>"
    )
    assert [str(r) for r in repair_osm(_osm(body)).repairs] == [
        "lanelet 20: dropped: its left and right borders are the same line (a lanelet of no width)"
    ]
