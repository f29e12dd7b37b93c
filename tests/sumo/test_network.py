"""Route mapping onto the SUMO net on every shipped map (docs/sumo.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coopcli.simulation.sumo.env import INSTALL_HINT, sumo_available
from tests.shipped_maps import SHIPPED_MAPS, found_maps

pytestmark = pytest.mark.skipif(not sumo_available(), reason=f"SUMO is not installed: {INSTALL_HINT}")

ROOT = Path(__file__).resolve().parents[2]
MAPS = SHIPPED_MAPS  # listed by name: a missing map fails instead of dropping out
LANELET2 = ROOT.parent / "shared/maps/lanelet2/mapping_example.osm"
# refused, with the reason the check must give (docs/sumo.md)
REFUSED = {"narrowing": "driven in both directions"}


def test_every_shipped_map_is_listed():
    assert found_maps() == set(MAPS)


@pytest.mark.parametrize("path", MAPS, ids=lambda p: p.stem)
def test_route_mapping(path: Path):
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.sumo.network import TOLERANCE, SumoMapError, scene_net

    m = load_scenario(path)
    if path.stem in REFUSED:
        with pytest.raises(SumoMapError, match=REFUSED[path.stem]):
            scene_net(m, path)
        return
    net = scene_net(m, path)
    assert len(net.routes) == len(m.routes)  # every route found
    for rm in net.routes:
        assert rm.edges and rm.max_dev <= TOLERANCE and not rm.off_s
        assert rm.covered[1] > rm.covered[0]  # the zones inside it: check_mapping


def test_plain_net_edges_are_the_route_lanes():
    """The net written from coop's lanes: a route's SUMO edges are its own lanes, centimetres off."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.sumo.network import build_net
    from coopcli.simulation.sumo.plain import edge_id

    m = load_scenario(ROOT / "maps/main-road.json")
    net = build_net(m, source="plain")
    for r, rm in zip(m.routes, net.routes):
        assert rm.edges == (edge_id(r.lane_ids[0]), edge_id(r.lane_ids[-1]))  # the junction lane is a connection
        assert rm.max_dev < 0.05


def test_lanelet2_scene_maps_through_the_plain_net():
    from coopcli.map.importer import ImportOptions, import_map
    from coopcli.simulation.sumo.network import TOLERANCE, scene_net

    if not LANELET2.is_file():
        pytest.skip(f"{LANELET2} not present")
    m = import_map(LANELET2, ImportOptions(origin=(49.0, 8.4), junction="c6"))  # c1 has traffic lights: refused
    net = scene_net(m)
    assert net.source == "plain" and max(rm.max_dev for rm in net.routes) <= TOLERANCE


def test_opendrive_source_refuses_a_lanelet2_scene_clearly():
    from dataclasses import replace

    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.sumo.network import SumoMapError, opendrive_file

    m = load_scenario(ROOT / "maps/main-road.json")
    with pytest.raises(SumoMapError, match="no OpenDRIVE file"):
        opendrive_file(replace(m, source={**m.source, "format": "lanelet2"}))


def test_net_offset_is_applied():
    """SUMO shifts the net (netOffset): a route's start lies on its first SUMO lane after the shift."""
    import numpy as np

    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.sumo.network import build_net

    path = ROOT / "maps/real/ind/bendplatz.json"
    m = load_scenario(path)
    for source in ("plain", "opendrive"):
        net = build_net(m, path, source=source)
        assert np.linalg.norm(net.offset) > 1.0  # this net is shifted
        assert np.allclose(net.to_map(net.to_sumo(m.routes[0].centerline[:3])), m.routes[0].centerline[:3])
        assert net.routes[0].max_dev < 0.5  # the shifted route lies on its SUMO lanes


def test_sweep_on_a_refused_map_stops_up_front_with_one_line(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "runs.sqlite"
    res = subprocess.run([sys.executable, "-m", "coopcli.cli.main", "simulate", "--simulator", "sumo", "--map",
                          str(ROOT / "maps/narrowing.json"), "--planners", "none", "--cav-shares", "0", "--seeds", "0",
                          "--jobs", "1", "-o", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode != 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "driven in both directions" in lines[0], res.stderr
    assert not out.exists()  # nothing ran
