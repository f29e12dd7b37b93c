"""Pictures of maps: one scenario map (`render_map`) and a whole road network (`render_map_overview`).

Matplotlib's object API (`Figure` + Agg canvas), no pyplot and no global state. Every item kind is
one collection (lanes, routes, zones, stop lines, ...), so a map with hundreds of routes and zones
renders in well under a second. Labels are placed without overlap (`label_layout`). When the
conflict zones of a scene sit too close together to label at the scale of the whole scene (real
junctions: a dozen zones within 20 m), a second panel beside the map shows the junction core
zoomed in, with the zone ids and right-of-way markers. Files are written atomically (temp file in
the same folder, then `os.replace`); the format follows the suffix: .png, .svg or .pdf.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib import patheffects as pe
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, ConnectionPatch, Patch, Rectangle
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from coopcli.errors import UsageError
from coopcli.fileio import atomic_write
from coopcli.geometry.polyline import arc_length, offset, position_at
from coopcli.map.network import FrameKind, Lane, MapFrame, RoadNetwork
from coopcli.map.scenario import ConflictZone, ScenarioMap, ZoneKind
from coopcli.report.resolution import DPI, check_dpi
from coopcli.report.label_layout import Label, Placement, place_labels, point_boxes
from coopcli.text import plural

FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
# Fixed metadata so re-rendering a map gives the same SVG/PDF bytes.
_METADATA = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}

# Figure layout [in]: a square map box, optionally the core box beside it, the legend on the right.
BOX = 6.8  # side of a map box
LEFT, BOTTOM, GAP, LEGEND_WIDTH, FIG_HEIGHT = 0.75, 0.68, 0.75, 2.45, 8.0
FIG_SIZE = (LEFT + BOX + LEGEND_WIDTH, FIG_HEIGHT)  # one map box
LANE_FACE = "#dedede"
JUNCTION_LANE_FACE = "#c6c6c6"
LANE_CENTERLINE = "#a3a3a3"
ARROW_COLOR = "#8c8c8c"
ZONE_FACE = (0.55, 0.0, 0.0, 0.6)  # dark red, alpha 0.6
ZONE_EDGE = "#4a0000"
PRIORITY_GREEN = "#1a9641"
YIELD_RED = "#d7191c"
CORE_EDGE = "#1f3f8f"
ZONE_STYLE = {  # kind -> (hatch, edge line style)
    ZoneKind.CROSSING: ("x", "solid"),
    ZoneKind.MERGING: ("//", "dashed"),
    ZoneKind.OPPOSING: ("..", "dotted"),
}
ARROW_SPACING = 15.0  # [m] between driving-direction arrowheads on a lane
ROUTE_LABEL_AHEAD = 4.0  # [m] route ids sit this far past the route's last target line
SIGN_SETBACK = 2.0  # [m] right-of-way markers sit this far upstream of the stop line
MARKER_RADIUS = 3.5  # [pt] of a right-of-way marker (labels keep off it)
MARKER_MERGE = 0.5  # [m] markers of one kind closer than this are one (routes sharing a lane share it)
MARGIN = 6.0  # [m] around the drawn content (at least)
VIEW_MARGIN = 0.3  # [scene radius] shown around the scene border
CORE_MARGIN = 4.0  # [m] around the zone ids and markers of the junction core
CORE_ROOM = 0.4  # [in] zone ids closer than this at the scene's scale call for the core panel
CORE_MIN_ZOOM = 1.8  # the core panel is drawn only when it magnifies at least this much
SCALE_BARS = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)  # [m]


@dataclass(frozen=True)
class Crop:
    """A square view of a map: centre (x, y) [m] and half side `radius` [m] (`--center`, `--radius`)."""

    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        if not (np.all(np.isfinite(self.center)) and np.isfinite(self.radius) and self.radius > 0):
            raise UsageError(f"must be a positive number of metres, got {self.radius}", where="--radius")


# ----------------------------------------------------------------------------- public API


def render_map(
    scenario: ScenarioMap,
    path: Path,
    *,
    dpi: int = DPI,
    show_lanes: bool = True,
    label_routes: bool = False,
    labels: bool = True,
    inset: bool = True,
    crop: Crop | None = None,
) -> None:
    """Draw a scenario map (lanes, routes, conflict zones, lines, right of way) to `path`.

    labels: False draws no ids at all; inset: False never adds the junction-core panel;
    crop: show only this square (then no core panel either).
    """
    fmt = _format_of(Path(path))
    check_dpi(dpi)
    fig = build_map_figure(scenario, dpi=dpi, show_lanes=show_lanes, label_routes=label_routes, labels=labels,
                           inset=inset, crop=crop)
    save_figure(fig, Path(path), dpi=dpi, fmt=fmt)


def render_map_overview(
    network: RoadNetwork,
    path: Path,
    *,
    highlight: ScenarioMap | None = None,
    dpi: int = DPI,
) -> None:
    """Draw every lane of a road network (junction lanes darker, junction ids labelled) to `path`.

    highlight: a scene whose border circle and name are drawn on top, e.g. the one chosen.
    """
    fmt = _format_of(Path(path))
    check_dpi(dpi)
    fig = build_overview_figure(network, highlight=highlight, dpi=dpi)
    save_figure(fig, Path(path), dpi=dpi, fmt=fmt)


def build_map_figure(
    scenario: ScenarioMap,
    *,
    dpi: int = DPI,
    show_lanes: bool = True,
    label_routes: bool = False,
    labels: bool = True,
    inset: bool = True,
    crop: Crop | None = None,
) -> Figure:
    """The figure `render_map` saves (for embedding in reports). Axes in metres, equal aspect.

    fig.axes[0] is the map; fig.axes[1], when present, the junction core zoomed in.
    """
    m = scenario
    if crop is not None:
        lo, hi = np.asarray(crop.center, float) - crop.radius, np.asarray(crop.center, float) + crop.radius
    else:
        # the scene (border, zones, gates) with a margin; routes run on, fainter, to the edge
        ring = [m.center[None, :] - m.radius, m.center[None, :] + m.radius]
        gates = [g.position[None, :] for g in (*m.entries, *m.exits)]
        lo, hi = _bounds([*ring, *gates, *(z.polygon for z in m.conflict_zones)],
                         margin=max(MARGIN, VIEW_MARGIN * m.radius))
    core = junction_core(m, float(np.max(hi - lo))) if inset and crop is None else None
    fig, ax = _new_figure(dpi, n_boxes=1 if core is None else 2)
    _set_view(ax, lo, hi)
    colors = _entry_colors(m)
    details = core is None  # zone ids and right-of-way markers: in the core panel when there is one
    _draw_scene(ax, m, colors, show_lanes=show_lanes, markers=details)
    panels = [(ax, details)]
    if core is not None:
        cax = _add_box(fig, dpi, 1)
        _set_view(cax, *core)
        _draw_scene(cax, m, colors, show_lanes=show_lanes, markers=True)
        _mark_core(ax, cax, *core)
        panels.append((cax, True))
    dropped = 0
    for a, with_details in panels:
        _add_scale_bar(a, float(np.diff(a.get_xlim())[0]))
        if labels:
            dropped += _place_map_labels(a, m, colors, zones=with_details, gates=a is ax,
                                         routes=label_routes).dropped

    kind = m.kind.value.replace("_", " ")
    ax.set_title(
        f"{m.name}  ·  {kind}  ·  {plural(len(m.routes), 'route')}, {plural(len(m.conflict_zones), 'conflict zone')}",
        fontsize=12,
        loc="left",
        pad=8,
    )
    if core is not None:
        zoom = float(np.diff(ax.get_xlim())[0] / np.diff(panels[1][0].get_xlim())[0])
        panels[1][0].set_title(f"junction core  ·  zoomed {zoom:.1f} ×", fontsize=11, loc="left", pad=8, color=CORE_EDGE)
    note = _frame_text(m.frame)
    if dropped:
        note = f"{plural(dropped, 'label')} left out for lack of room: zoom in with --center X,Y --radius R  ·  " + note
    fig.text(0.99, 0.012, note, ha="right", va="bottom", fontsize=7, color="#555555")
    _map_legend(fig, m, colors, core is not None)
    return fig


def junction_core(m: ScenarioMap, view_size: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo (2,), hi (2,)) [m] of the junction core (zone ids, right-of-way markers) when its zone ids
    sit closer than CORE_ROOM at the scale of a view `view_size` [m] wide and a panel of it magnifies at
    least CORE_MIN_ZOOM; else None."""
    if len(m.conflict_zones) < 2:
        return None
    c = np.array([_polygon_centroid(z.polygon) for z in m.conflict_zones])
    d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    if d.min() * BOX / view_size >= CORE_ROOM:
        return None
    # zone ids and markers, not whole zones: a long merging zone would widen the view for little gain
    lo, hi = _bounds([c, *_marker_points(m)], margin=CORE_MARGIN)
    if view_size / float(np.max(hi - lo)) < CORE_MIN_ZOOM:
        return None
    return lo, hi


def build_overview_figure(network: RoadNetwork, *, highlight: ScenarioMap | None = None, dpi: int = DPI) -> Figure:
    """The figure `render_map_overview` saves."""
    fig, ax = _new_figure(dpi)
    lanes = list(network.lanes.values())
    pts = [ln.centerline for ln in lanes]
    if highlight is not None:
        pts += [highlight.center[None, :] - highlight.radius, highlight.center[None, :] + highlight.radius]
    lo, hi = _bounds(pts) if pts else (np.array([-50.0, -50.0]), np.array([50.0, 50.0]))
    _set_view(ax, lo, hi)
    extent = float(np.max(hi - lo))
    if lanes:
        _draw_lanes(ax, lanes, arrow_spacing=max(ARROW_SPACING, extent / 40), zorder=1)

    # junction ids at the centroid of their lanes' points, so a scene can be chosen by id
    ids = []
    for jid, junction in sorted(network.junctions.items()):
        jl = [network.lanes[i].centerline for i in junction.lane_ids if i in network.lanes]
        if jl:
            ids.append(Label(tuple(np.vstack(jl).mean(axis=0)), jid, {
                "fontsize": 7, "color": "#1f3f8f", "weight": "bold",
                "path_effects": [pe.withStroke(linewidth=2.2, foreground="white")]}))

    handles: list = [
        Patch(fc=LANE_FACE, ec="none", label="lane"),
        Patch(fc=JUNCTION_LANE_FACE, ec="none", label="junction lane"),
        Line2D([], [], color="#1f3f8f", marker="$J$", ls="none", label="junction id"),
    ]
    if highlight is not None:
        ax.add_patch(Circle(tuple(highlight.center), highlight.radius, fill=False, ls=(0, (6, 4)), lw=1.6,
                            ec=YIELD_RED, zorder=7))
        ax.text(highlight.center[0], highlight.center[1] + highlight.radius, f" {highlight.name}", color=YIELD_RED,
                fontsize=9, ha="center", va="bottom", zorder=7,
                path_effects=[pe.withStroke(linewidth=2.5, foreground="white")])
        handles.append(Line2D([], [], color=YIELD_RED, ls=(0, (6, 4)), label="chosen scene"))
    bar = _add_scale_bar(ax, extent)
    place_labels(ax, ids, obstacles=_artist_box(ax, bar))
    name = network.name or "road network"
    fmt = f"{network.source_format}  ·  " if network.source_format else ""
    ax.set_title(f"{name}  ·  {fmt}{plural(len(network.lanes), 'lane')}, {plural(len(network.junctions), 'junction')}",
                 fontsize=12, loc="left", pad=8)
    fig.text(0.99, 0.012, _frame_text(network.frame), ha="right", va="bottom", fontsize=7, color="#555555")
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=_legend_anchor(fig), fontsize=8, frameon=False)
    return fig


def save_figure(fig: Figure, path: Path, *, dpi: int = DPI, fmt: str | None = None, tight: bool = False) -> None:
    """Save `fig` atomically: a temp file in the same folder, then `os.replace` onto `path`.

    tight: crop the page to what is drawn (bbox_inches="tight"), so nothing outside the figure is cut.
    """
    path = Path(path)
    fmt = fmt or _format_of(path)
    check_dpi(dpi)
    extra = {"bbox_inches": "tight", "pad_inches": 0.15} if tight else {}
    atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi, metadata=_METADATA[fmt], facecolor="white",
                                               **extra))


# ----------------------------------------------------------------------------- layout helpers


def _format_of(path: Path) -> str:
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise UsageError(f"cannot write '{path.suffix or path.name}': use one of {', '.join(FORMATS)}", path=str(path))
    return fmt


def _new_figure(dpi: int, n_boxes: int = 1) -> tuple[Figure, Axes]:
    """A figure with room for `n_boxes` square map boxes side by side and the legend; the first box's axes."""
    width = LEFT + n_boxes * BOX + (n_boxes - 1) * GAP + LEGEND_WIDTH
    fig = Figure(figsize=(width, FIG_HEIGHT), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    return fig, _add_box(fig, dpi, 0)


def _add_box(fig: Figure, dpi: int, k: int) -> Axes:
    """The axes of map box `k` (0: leftmost), in metres."""
    w, h = fig.get_size_inches()
    ax = fig.add_axes(((LEFT + k * (BOX + GAP)) / w, BOTTOM / h, BOX / w, BOX / h))
    ax.set_aspect("equal", adjustable="box")  # limits are already square (`_set_view`)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7, colors="#555555")
    ax.grid(True, color="#eeeeee", lw=0.6, zorder=0)
    ax.set_axisbelow(True)
    for spine in ax.spines.values():
        spine.set_color("#bbbbbb")
    return ax


def _legend_anchor(fig: Figure) -> tuple[float, float]:
    """Figure-fraction (x, y) of the legend's upper left corner: right of the last map box."""
    w, h = fig.get_size_inches()
    return 1.0 - (LEGEND_WIDTH - 0.2) / w, (BOTTOM + BOX + 0.1) / h


def _bounds(point_sets: list[np.ndarray], margin: float = MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo (2,), hi (2,)) [m] of the point sets, grown by `margin` [m]."""
    allp = np.vstack([np.asarray(p, dtype=float).reshape(-1, 2) for p in point_sets])
    return allp.min(axis=0) - margin, allp.max(axis=0) + margin


def _set_view(ax: Axes, lo: np.ndarray, hi: np.ndarray) -> None:
    """Limits that contain [lo, hi] and have the axes box's aspect, so 1 m is as long in x as in y."""
    pos = ax.get_position()
    fw, fh = ax.figure.get_size_inches()
    box_w, box_h = pos.width * fw, pos.height * fh
    center, size = (np.asarray(lo) + np.asarray(hi)) / 2, np.maximum(np.asarray(hi) - np.asarray(lo), 1.0)
    scale = max(size[0] / box_w, size[1] / box_h)  # [m per inch]
    half = np.array([box_w, box_h]) * scale / 2
    ax.set_xlim(center[0] - half[0], center[0] + half[0])
    ax.set_ylim(center[1] - half[1], center[1] + half[1])


def _add_scale_bar(ax: Axes, extent: float) -> AnchoredSizeBar:
    size = max([b for b in SCALE_BARS if b <= extent / 4] or [SCALE_BARS[0]])
    bar = AnchoredSizeBar(
        ax.transData, size, f"{size} m", loc="lower left", pad=0.5, borderpad=0.6, sep=3,
        size_vertical=extent / 250, color="#222222", frameon=True, fontproperties={"size": 8},
    )
    bar.patch.set(alpha=0.85, ec="#cccccc", fc="white")
    bar.set_zorder(10)
    ax.add_artist(bar)
    return bar


def _artist_box(ax: Axes, artist) -> np.ndarray:
    """(1, 4) display box [px] of an artist drawn in `ax`."""
    b = artist.get_window_extent(ax.figure.canvas.get_renderer())
    return np.array([[b.x0, b.y0, b.x1, b.y1]])


def _frame_text(frame: MapFrame) -> str:
    parts = [f"frame: {frame.kind.value}"]
    if frame.kind is FrameKind.UTM and frame.utm_zone is not None:
        parts.append(f"UTM zone {frame.utm_zone}")
    if frame.origin_lat is not None and frame.origin_lon is not None:
        parts.append(f"origin {frame.origin_lat:.6f}°, {frame.origin_lon:.6f}°")
    if frame.proj:
        parts.append(frame.proj if len(frame.proj) <= 60 else frame.proj[:57] + "...")
    if frame.offset != (0.0, 0.0):
        parts.append(f"offset ({frame.offset[0]:.1f}, {frame.offset[1]:.1f}) m")
    parts.append("x, y in metres")
    return "  ·  ".join(parts)


# ----------------------------------------------------------------------------- drawing


def _draw_scene(ax: Axes, m: ScenarioMap, colors: dict[str, tuple], *, show_lanes: bool, markers: bool) -> None:
    """Everything of the scene but the labels: lanes, border, routes, zones, lines, right of way."""
    if show_lanes and m.lanes:
        _draw_lanes(ax, m.lanes, arrow_spacing=ARROW_SPACING, zorder=1)
    ax.add_patch(
        Circle(tuple(m.center), m.radius, fill=False, ls=(0, (6, 4)), lw=1.0, ec="#555555", zorder=2)
    )
    _draw_routes(ax, m, colors)
    _draw_zones(ax, m.conflict_zones)
    _draw_zone_lines(ax, m)
    if markers:
        _draw_right_of_way(ax, m)


def _draw_lanes(ax: Axes, lanes: list[Lane] | tuple[Lane, ...], *, arrow_spacing: float, zorder: float) -> None:
    """Lane corridors (centerline +- width/2), thin centerlines and driving-direction arrowheads."""
    polys, faces, centers, arrows = [], [], [], []
    for ln in lanes:
        c = ln.centerline
        half = ln.width / 2
        polys.append(np.vstack([offset(c, half), offset(c, -half)[::-1]]))
        faces.append(JUNCTION_LANE_FACE if ln.junction_id is not None else LANE_FACE)
        centers.append(c)
        arrows.extend(_arrowheads(c, ln.width, arrow_spacing))
    ax.add_collection(PolyCollection(polys, facecolors=faces, edgecolors=faces, linewidths=0.3, zorder=zorder))
    ax.add_collection(LineCollection(centers, colors=LANE_CENTERLINE, linewidths=0.5, zorder=zorder + 0.1))
    if arrows:
        ax.add_collection(PolyCollection(arrows, facecolors=ARROW_COLOR, edgecolors="none", zorder=zorder + 0.2))


def _arrowheads(c: np.ndarray, width: np.ndarray, spacing: float) -> list[np.ndarray]:
    """Small triangles (3, 2) pointing along the polyline, every `spacing` m (at least one, mid-lane)."""
    s = arc_length(c)
    total = float(s[-1])
    if total < 1.0:
        return []
    k = max(int(total // spacing), 1)
    sq = (np.arange(k) + 0.5) * total / k
    p = position_at(c, s, sq)
    ahead = position_at(c, s, np.minimum(sq + 0.5, total)) - position_at(c, s, np.maximum(sq - 0.5, 0.0))
    t = ahead / np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9)
    n = np.column_stack([-t[:, 1], t[:, 0]])
    size = np.clip(0.4 * np.interp(sq, s, width), 0.6, 1.6)[:, None]  # [m] arrow length
    tri = np.stack([p + t * size * 0.6, p - t * size * 0.4 + n * size * 0.4, p - t * size * 0.4 - n * size * 0.4], axis=1)
    return list(tri)


def _entry_colors(m: ScenarioMap) -> dict[str, tuple]:
    """One qualitative colour per entry (in the order of `m.entries`, then of first use by a route)."""
    ids = [g.id for g in m.entries]
    for r in m.routes:
        if r.entry_id not in ids:
            ids.append(r.entry_id)
    cmap = colormaps["tab10" if len(ids) <= 10 else "tab20"]
    return {e: cmap(i % cmap.N) for i, e in enumerate(ids)}


def _split_route(r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Route centerline before, inside and after the scene border [s_entry, s_exit]."""
    s0, s1 = float(np.clip(r.s_entry, r.s[0], r.s[-1])), float(np.clip(r.s_exit, r.s[0], r.s[-1]))

    def piece(a: float, b: float) -> np.ndarray:
        mid = r.s[(r.s > a) & (r.s < b)]
        return position_at(r.centerline, r.s, np.concatenate([[a], mid, [b]]))

    return piece(r.s[0], s0), piece(s0, s1), piece(s1, r.s[-1])


def _draw_routes(ax: Axes, m: ScenarioMap, colors: dict[str, tuple]) -> None:
    inside, outside, in_c, out_c = [], [], [], []
    for r in m.routes:
        before, mid, after = _split_route(r)
        col = colors[r.entry_id]
        inside.append(mid)
        in_c.append(col)
        outside += [before, after]
        out_c += [col, col]
    # above the zones (zorder 4), so one sees which routes run through a zone
    ax.add_collection(LineCollection(outside, colors=out_c, linewidths=1.1, alpha=0.3, zorder=4.5, capstyle="round"))
    ax.add_collection(LineCollection(inside, colors=in_c, linewidths=1.3, alpha=0.9, zorder=4.6, capstyle="round"))


def _route_label_points(m: ScenarioMap) -> list[np.ndarray]:
    """Per route the anchor (2,) [m] of its id: just past its last target line, where routes of one entry
    have parted (mid-scene for a route through no zone)."""
    last: dict[str, float] = {}
    for z in m.conflict_zones:
        for zr in z.routes:
            last[zr.route_id] = max(last.get(zr.route_id, -np.inf), zr.s_target)
    out = []
    for r in m.routes:
        s = min(last.get(r.id, 0.5 * (r.s_entry + r.s_exit)) + ROUTE_LABEL_AHEAD, r.s_exit)
        out.append(position_at(r.centerline, r.s, s))
    return out


def _polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon ring (m, 2); the vertex mean when the area is ~0."""
    x, y = poly[:, 0], poly[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    a = cross.sum() / 2
    if abs(a) < 1e-9:
        return poly.mean(axis=0)
    return np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6 * a)


def _draw_zones(ax: Axes, zones: tuple[ConflictZone, ...]) -> None:
    for kind, (hatch, ls) in ZONE_STYLE.items():
        polys = [z.polygon for z in zones if z.kind is kind]
        if polys:
            ax.add_collection(PolyCollection(polys, facecolors=[ZONE_FACE], edgecolors=ZONE_EDGE, linewidths=0.9,
                                             linestyles=ls, hatch=hatch, zorder=4))


def _cross_bars(m: ScenarioMap, which: str) -> list[np.ndarray]:
    """Bars (2, 2) across each zone route at its stop or target line, length = route width there."""
    idx = m.route_index()
    bars = []
    for z in m.conflict_zones:
        for zr in z.routes:
            r = m.routes[idx[zr.route_id]]
            s = zr.s_stop if which == "stop" else zr.s_target
            p = position_at(r.centerline, r.s, s)
            h = np.interp(s, r.s, np.unwrap(r.heading))
            n = np.array([-np.sin(h), np.cos(h)]) * np.interp(s, r.s, r.width) / 2
            bars.append(np.stack([p - n, p + n]))
    return bars


def _draw_zone_lines(ax: Axes, m: ScenarioMap) -> None:
    stops, targets = _cross_bars(m, "stop"), _cross_bars(m, "target")
    if stops:
        ax.add_collection(LineCollection(stops, colors="black", linewidths=2.2, zorder=5, capstyle="butt"))
        ax.add_collection(LineCollection(targets, colors="#222222", linewidths=0.9, linestyles=(0, (2.5, 1.5)),
                                         zorder=5))


def right_of_way_marks(zone: ConflictZone) -> tuple[set[str], set[str]]:
    """(prioritized, yielding) route ids of a zone.

    prioritized: routes that have right of way over every route they conflict with in the zone.
    yielding: routes that yield to at least one route in the zone.
    """
    high = {p.high for p in zone.priority}
    low = {p.low for p in zone.priority}
    return high - low, low


def _marker_points(m: ScenarioMap) -> tuple[np.ndarray, np.ndarray]:
    """(prioritized (P, 2), yielding (Q, 2)) [m]: one marker SIGN_SETBACK before the stop line of each
    zone route that has priority over all / yields, one per place (routes sharing a lane share it; where
    a route has priority in one zone and yields in another at the same place, the yield sign)."""
    idx = m.route_index()
    prio_xy, yield_xy = [], []
    for z in m.conflict_zones:
        prioritized, yielding = right_of_way_marks(z)
        for zr in z.routes:
            if zr.route_id not in prioritized and zr.route_id not in yielding:
                continue
            r = m.routes[idx[zr.route_id]]
            p = position_at(r.centerline, r.s, max(zr.s_stop - SIGN_SETBACK, float(r.s[0])))
            (prio_xy if zr.route_id in prioritized else yield_xy).append(p)

    yields = _merge_close(yield_xy, [])
    return _merge_close(prio_xy, yields), yields


def _merge_close(xy: list, taken: np.ndarray | list) -> np.ndarray:
    """(K, 2): the points of `xy` in order, each left out when it lies within MARKER_MERGE of one kept
    before it or of a point of `taken` (so a place where a route yields shows the yield sign only)."""
    kept: list[np.ndarray] = list(np.asarray(taken, float).reshape(-1, 2))
    n_taken = len(kept)
    for p in xy:
        if all(np.hypot(*(p - q)) >= MARKER_MERGE for q in kept):
            kept.append(np.asarray(p, float))
    return np.array(kept[n_taken:]).reshape(-1, 2)


def _draw_right_of_way(ax: Axes, m: ScenarioMap) -> None:
    """Green triangle before the stop line of prioritized routes, an inverted red-rimmed one (the sign) for yielders."""
    prio_xy, yield_xy = _marker_points(m)
    if len(prio_xy):
        ax.scatter(prio_xy[:, 0], prio_xy[:, 1], marker="^", s=28, c=PRIORITY_GREEN, edgecolors="white",
                   linewidths=0.6, zorder=7)
    if len(yield_xy):
        ax.scatter(yield_xy[:, 0], yield_xy[:, 1], marker="v", s=30, c="white", edgecolors=YIELD_RED, linewidths=1.4,
                   zorder=7)


def _place_map_labels(ax: Axes, m: ScenarioMap, colors: dict[str, tuple], *, zones: bool, gates: bool,
                      routes: bool) -> Placement:
    """Zone ids (on their zone), entry labels (bold with 'main' for main-road entries, upstream of the
    border), exit labels (small, inside) and route ids, placed so that none overlaps another or a
    right-of-way marker; the axes' limits must be final."""
    labels: list[Label] = []
    if zones:
        stroke = [pe.withStroke(linewidth=1.8, foreground=ZONE_EDGE)]
        size = 7 if len(m.conflict_zones) <= 40 else 5
        labels += [Label(tuple(_polygon_centroid(z.polygon)), z.id, {
            "fontsize": size, "color": "white", "weight": "bold", "path_effects": stroke})
            for z in m.conflict_zones]
    if gates:
        major = set(m.major_entries)
        for g in m.entries:
            back = -np.array([np.cos(g.heading), np.sin(g.heading)]) * 5.0  # [m] upstream, outside the border
            labels.append(Label(tuple(g.position + back), f"{g.id} · main" if g.id in major else g.id, {
                "fontsize": 8, "weight": "bold" if g.id in major else "normal", "color": "black",
                "bbox": {"boxstyle": "round,pad=0.25", "fc": "white", "ec": colors.get(g.id, "#777777"),
                         "lw": 2.0 if g.id in major else 1.0}}))
        for g in m.exits:  # inside the border, so they do not collide with the entry labels outside
            before = -np.array([np.cos(g.heading), np.sin(g.heading)]) * 4.0
            labels.append(Label(tuple(g.position + before), g.id, {
                "fontsize": 6.5, "color": "#555555", "style": "italic",
                "path_effects": [pe.withStroke(linewidth=2, foreground="white")]}))
    if routes:
        labels += [Label(tuple(p), r.id, {"fontsize": 6, "color": colors[r.entry_id],
                                          "path_effects": [pe.withStroke(linewidth=2, foreground="white")]})
                   for r, p in zip(m.routes, _route_label_points(m))]
    obstacles = [_artist_box(ax, a) for a in ax.artists]  # the scale bar
    if zones:  # the right-of-way markers are drawn where the zone ids are
        obstacles += [point_boxes(ax, xy, MARKER_RADIUS) for xy in _marker_points(m)]
    return place_labels(ax, labels, obstacles=np.vstack(obstacles) if obstacles else None)


def _mark_core(ax: Axes, cax: Axes, lo: np.ndarray, hi: np.ndarray) -> None:
    """The core panel's view as a rectangle on the map, joined to the panel by two lines."""
    (x0, x1), (y0, y1) = cax.get_xlim(), cax.get_ylim()
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec=CORE_EDGE, lw=1.2, zorder=8))
    for ya, yb in ((y1, y1), (y0, y0)):
        ax.figure.add_artist(ConnectionPatch((x1, ya), (x0, yb), coordsA=ax.transData, coordsB=cax.transData,
                                             color=CORE_EDGE, lw=0.8, alpha=0.6, zorder=0))
    for spine in cax.spines.values():
        spine.set(color=CORE_EDGE, lw=1.2)


def _map_legend(fig: Figure, m: ScenarioMap, colors: dict[str, tuple], core: bool) -> None:
    kinds = [k for k in ZoneKind if any(z.kind is k for z in m.conflict_zones)] or [ZoneKind.CROSSING]
    handles: list = [
        Patch(fc=ZONE_FACE, ec=ZONE_EDGE, hatch=ZONE_STYLE[k][0], ls=ZONE_STYLE[k][1], label=f"{k.value} zone")
        for k in kinds
    ]
    handles += [
        Line2D([], [], color="black", lw=2.2, label="stop line"),
        Line2D([], [], color="#222222", lw=0.9, ls=(0, (2.5, 1.5)), label="target line"),
        Line2D([], [], marker="^", ls="none", ms=6, mfc=PRIORITY_GREEN, mec="white", label="has priority (over all)"),
        Line2D([], [], marker="v", ls="none", ms=6, mfc="white", mec=YIELD_RED, mew=1.4, label="yields"),
        Line2D([], [], color="#555555", lw=1.0, ls=(0, (6, 4)), label="scene border"),
        Patch(fc=LANE_FACE, ec="none", label="lane"),
    ]
    if core:
        handles.append(Patch(fc="none", ec=CORE_EDGE, lw=1.2, label="junction core (zoomed)"))
    major = set(m.major_entries)
    for e, col in colors.items():
        handles.append(Line2D([], [], color=col, lw=2, label=f"from {e}" + (" (main)" if e in major else "")))
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=_legend_anchor(fig), fontsize=8, frameon=False,
               handlelength=2.2)
