"""The map pictures: file format, atomic write, and the conflict zone where it belongs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from coopcli.errors import UsageError
from coopcli.geometry.polyline import arc_length, headings
from coopcli.map.network import Junction, Lane, MapFrame, RoadNetwork
from coopcli.map.scenario import (
    ConflictZone,
    Gate,
    PriorityPair,
    PrioritySource,
    Route,
    ScenarioMap,
    SceneKind,
    ZoneKind,
    ZoneRoute,
)
from coopcli.report.map_plot import (
    build_map_figure,
    render_map,
    render_map_overview,
    right_of_way_marks,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
WIDTH = 3.5  # [m]
RADIUS = 50.0  # [m]


def _route(rid: str, entry: str, exit_: str, lane: str, start, end) -> Route:
    n = 321  # 0.5 m steps over 160 m
    c = np.linspace(start, end, n)
    s = arc_length(c)
    return Route(
        id=rid,
        entry_id=entry,
        exit_id=exit_,
        lane_ids=(lane,),
        centerline=c,
        s=s,
        heading=headings(c),
        curvature=np.zeros(n),
        speed_limit=np.full(n, 50 / 3.6),
        width=np.full(n, WIDTH),
        lane_index=np.zeros(n, dtype=int),
        s_entry=80.0 - RADIUS,
        s_exit=80.0 + RADIUS,
    )


def crossing_scene() -> ScenarioMap:
    """Two straight routes crossing at the origin: west->east (main road) and south->north."""
    ra = _route("W-E", "W", "E", "a", (-80.0, 0.0), (80.0, 0.0))
    rb = _route("S-N", "S", "N", "b", (0.0, -80.0), (0.0, 80.0))
    lanes = tuple(Lane(r.lane_ids[0], r.centerline[::20], np.full(len(r.centerline[::20]), WIDTH), 50 / 3.6, ())
                  for r in (ra, rb))
    h = WIDTH / 2
    zone = ConflictZone(
        id="z0",
        kind=ZoneKind.CROSSING,
        polygon=np.array([[-h, -h], [h, -h], [h, h], [-h, h]]),
        routes=(ZoneRoute("W-E", 80.0 - h, 80.0 + h), ZoneRoute("S-N", 80.0 - h, 80.0 + h)),
        priority=(PriorityPair("W-E", "S-N", PrioritySource.SIGN),),
    )
    return ScenarioMap(
        name="synthetic-cross",
        kind=SceneKind.MAIN_ROAD,
        center=np.zeros(2),
        radius=RADIUS,
        frame=MapFrame(),
        lanes=lanes,
        routes=(ra, rb),
        conflict_zones=(zone,),
        entries=(Gate("W", "a", np.array([-RADIUS, 0.0]), 0.0), Gate("S", "b", np.array([0.0, -RADIUS]), np.pi / 2)),
        exits=(Gate("E", "a", np.array([RADIUS, 0.0]), 0.0), Gate("N", "b", np.array([0.0, RADIUS]), np.pi / 2)),
        major_entries=("W",),
        source={"format": "synthetic"},
    )


def _is_zone_red(img: np.ndarray) -> np.ndarray:
    """Mask of pixels in the zone's dark red (alpha 0.6 over grey/white) or its hatch edge."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > g + 0.2) & (r > b + 0.2) & (np.abs(g - b) < 0.08) & (r < 0.8)


def test_render_map_writes_png_with_zone_at_its_place(tmp_path: Path) -> None:
    scene = crossing_scene()
    out = tmp_path / "map.png"
    render_map(scene, out, dpi=100)

    data = out.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 20_000
    assert [p.name for p in tmp_path.iterdir()] == ["map.png"]  # no temp file left behind

    img = imread(out)
    fig = build_map_figure(scene, dpi=100)
    fig.canvas.draw()  # applies the equal aspect, as saving does
    ax = fig.axes[0]
    assert img.shape[:2] == (round(fig.get_figheight() * 100), round(fig.get_figwidth() * 100))
    x, y = ax.transData.transform((0.0, 0.0))
    row, col = int(round(img.shape[0] - y)), int(round(x))
    half_px = int(abs(ax.transData.transform((WIDTH / 2, 0))[0] - x))  # zone half width in pixels
    assert half_px >= 3
    window = _is_zone_red(img[row - half_px : row + half_px, col - half_px : col + half_px])
    assert window.mean() > 0.3
    # and the red is only there: nowhere far from the zone (the legend lies right of the axes)
    red = _is_zone_red(img)
    axes_cols = int(ax.get_window_extent().x1)
    rows, cols = np.nonzero(red[:, :axes_cols])
    assert np.all(np.hypot(rows - row, cols - col) < 3 * half_px)


def test_right_of_way_marks() -> None:
    zone = crossing_scene().conflict_zones[0]
    assert right_of_way_marks(zone) == ({"W-E"}, {"S-N"})


def test_render_map_svg_pdf_and_bad_suffix(tmp_path: Path) -> None:
    scene = crossing_scene()
    render_map(scene, tmp_path / "m.svg", label_routes=True, show_lanes=False)
    assert (tmp_path / "m.svg").read_text()[:200].lstrip().startswith("<?xml")
    render_map(scene, tmp_path / "m.pdf")
    assert (tmp_path / "m.pdf").read_bytes()[:5] == b"%PDF-"
    with pytest.raises(UsageError):
        render_map(scene, tmp_path / "m.bmpx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pdf", "m.svg"]


def test_render_map_overview(tmp_path: Path) -> None:
    w = np.full(2, WIDTH)
    lanes = {
        "in": Lane("in", np.array([[-60.0, 0.0], [-5.0, 0.0]]), w, 13.9, ("j1", "j2"), road_id="1"),
        "j1": Lane("j1", np.array([[-5.0, 0.0], [5.0, 0.0]]), w, 13.9, ("out",), junction_id="J7"),
        "j2": Lane("j2", np.array([[-5.0, 0.0], [0.0, 2.0], [2.0, 8.0]]), np.full(3, WIDTH), 8.0, (), junction_id="J7"),
        "out": Lane("out", np.array([[5.0, 0.0], [60.0, 0.0]]), w, 13.9, ()),
    }
    net = RoadNetwork(lanes, junctions={"J7": Junction("J7", "main", ("j1", "j2"))}, source_format="opendrive", name="tiny")
    out = tmp_path / "overview.png"
    render_map_overview(net, out, highlight=crossing_scene())
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["overview.png"]


def grid_scene(n_each: int = 50, n_zones: int = 200) -> ScenarioMap:
    """n_each west->east and n_each south->north routes on a 2 m grid, n_zones crossing zones."""
    base = crossing_scene()
    offs = (np.arange(n_each) - n_each / 2) * 2.0
    routes = [_route(f"h{i}", "W", "E", "a", (-80.0, y), (80.0, y)) for i, y in enumerate(offs)]
    routes += [_route(f"v{i}", "S", "N", "b", (x, -80.0), (x, 80.0)) for i, x in enumerate(offs)]
    zones = []
    h = 0.9
    for k in range(n_zones):
        i, j = k % n_each, k // n_each
        x, y = offs[j], offs[i]
        zones.append(ConflictZone(
            id=f"z{k}", kind=list(ZoneKind)[k % 3],
            polygon=np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]]),
            routes=(ZoneRoute(f"h{i}", 80 + x - h, 80 + x + h), ZoneRoute(f"v{j}", 80 + y - h, 80 + y + h)),
            priority=(PriorityPair(f"h{i}", f"v{j}", PrioritySource.MAP_RULE),),
        ))
    return dataclasses.replace(base, routes=tuple(routes), conflict_zones=tuple(zones))


def test_render_map_draws_a_big_scene(tmp_path: Path) -> None:
    # speed is measured by bench/, not here: this checks 100 routes and 200 zones render at all
    scene = grid_scene()
    assert (len(scene.routes), len(scene.conflict_zones)) == (100, 200)
    render_map(scene, tmp_path / "big.png", label_routes=True)
    assert (tmp_path / "big.png").read_bytes()[:8] == PNG_MAGIC


# ----------------------------------------------------------------------------- labels on real maps

from matplotlib.text import Text  # noqa: E402

from coopcli.map.scenario_io import load_scenario  # noqa: E402
from coopcli.report.label_layout import overlapping_pairs, text_box  # noqa: E402
from coopcli.report.map_plot import MARKER_RADIUS, Crop, junction_core  # noqa: E402
from tests.conftest import REPO  # noqa: E402

BENDPLATZ = REPO / "maps/real/ind/bendplatz.json"  # inD location 1: 15 zones within ~20 m
CROWDED = [BENDPLATZ, REPO / "maps/real/ind/frankenburg.json", REPO / "maps/main-road.json"]
ROOMY = [REPO / "maps/roundabout-4.json", REPO / "maps/roundabout-3.json"]


def _texts(ax) -> list[Text]:
    """Every text drawn inside the axes' area (not the title or tick labels), visible ones only."""
    return [t for t in ax.texts if t.get_visible() and t.get_text().strip()]


def _boxes(fig, ax) -> np.ndarray:
    renderer = fig.canvas.get_renderer()
    return np.array([text_box(t, renderer) for t in _texts(ax)]).reshape(-1, 4)


@pytest.mark.parametrize("path", CROWDED + ROOMY + [REPO / "maps/real/opendd/rdb1.json"], ids=lambda p: p.stem)
def test_no_two_labels_overlap(path: Path) -> None:
    m = load_scenario(path)
    fig = build_map_figure(m, label_routes=True)
    fig.canvas.draw()
    for ax in fig.axes:
        boxes = _boxes(fig, ax)
        pairs = overlapping_pairs(boxes)
        texts = [t.get_text() for t in _texts(ax)]
        assert not pairs, [(texts[i], texts[j]) for i, j in pairs]
        # nor do two right-of-way markers (scatter collections) where they are drawn
        from matplotlib.collections import PathCollection

        pts = [ax.transData.transform(c.get_offsets()) for c in ax.collections if isinstance(c, PathCollection)]
        if pts:
            d = np.vstack(pts)
            gap = np.hypot(*(d[:, None] - d[None, :]).transpose(2, 0, 1)) + np.eye(len(d)) * 1e9
            assert gap.min() >= 2 * MARKER_RADIUS * fig.dpi / 72, path.stem
    # nothing was left out to get there: every zone, entry and exit id is on the picture
    shown = {t.get_text().split(" ·")[0] for ax in fig.axes for t in _texts(ax)}
    ids = {z.id for z in m.conflict_zones} | {g.id for g in (*m.entries, *m.exits)}
    assert ids <= shown, ids - shown


def test_bendplatz_core_is_zoomed_beside_the_map() -> None:
    m = load_scenario(BENDPLATZ)
    fig = build_map_figure(m)
    fig.canvas.draw()
    main, core = fig.axes[:2]
    zoom = np.diff(main.get_xlim())[0] / np.diff(core.get_xlim())[0]
    assert zoom >= 3.0
    zone_ids = {z.id for z in m.conflict_zones}
    assert {t.get_text() for t in _texts(core)} >= zone_ids  # the zone ids are in the core panel ...
    assert not zone_ids & {t.get_text() for t in _texts(main)}  # ... not crammed into the whole-scene view
    # every zone id sits at least 3 mm from every other one in the core panel
    c = np.array([t.get_window_extent(fig.canvas.get_renderer()).get_points().mean(axis=0)
                  for t in _texts(core) if t.get_text() in zone_ids])
    d = np.hypot(*(c[:, None] - c[None, :]).transpose(2, 0, 1)) + np.eye(len(c)) * 1e9
    assert d.min() / fig.dpi * 25.4 >= 3.0
    # and the right-of-way markers are drawn only there, so they are >= 1 mm apart on average
    assert len(core.collections) > len(main.collections)


@pytest.mark.parametrize("path", ROOMY, ids=lambda p: p.stem)
def test_roomy_maps_get_no_core_panel(path: Path) -> None:
    m = load_scenario(path)
    assert junction_core(m, 110.0) is None
    assert len(build_map_figure(m).axes) == 1


def test_crop_shows_the_square_around_the_center(tmp_path: Path) -> None:
    m = load_scenario(BENDPLATZ)
    fig = build_map_figure(m, crop=Crop((56.0, -33.0), 9.0))
    fig.canvas.draw()
    assert len(fig.axes) == 1  # cropping replaces the core panel
    ax = fig.axes[0]
    assert np.allclose(ax.get_xlim(), (47.0, 65.0)) and np.allclose(ax.get_ylim(), (-42.0, -24.0))
    shown = {t.get_text() for t in _texts(ax)}
    assert {"Z7", "Z8", "Z9"} <= shown and not shown & {"E1", "E4"}  # gates lie 40 m out
    assert not overlapping_pairs(_boxes(fig, ax))
    render_map(m, tmp_path / "crop.png", crop=Crop((56.0, -33.0), 9.0))
    assert imread(tmp_path / "crop.png").shape[:2] == (1200, 1500)
    with pytest.raises(UsageError, match="--radius"):
        Crop((0.0, 0.0), -1.0)


def test_no_labels_draws_no_text() -> None:
    fig = build_map_figure(load_scenario(BENDPLATZ), labels=False, label_routes=True)
    assert fig.axes and all(not _texts(ax) for ax in fig.axes)


@pytest.mark.parametrize("dpi", [-3, 0, 5, 5000])
def test_dpi_out_of_range_is_a_usage_error(tmp_path: Path, dpi: int) -> None:
    with pytest.raises(UsageError, match="--dpi"):
        render_map(crossing_scene(), tmp_path / "m.png", dpi=dpi)
    assert list(tmp_path.iterdir()) == []
