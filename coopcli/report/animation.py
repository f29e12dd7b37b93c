"""Animation of one simulated run: CAVs and HDVs as rectangles over the scene (GIF or MP4).

CAVs are blue, HDVs orange; a CAV bound by the current maneuver carries its rank in the
priority set (0 = goes first), conflict zones are shaded dark red, occupied zones darker.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.collections import PolyCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from coopcli.errors import UsageError
from coopcli.fileio import atomic_write
from coopcli.map.scenario import ScenarioMap
from coopcli.report.map_plot import _add_scale_bar, _bounds, _draw_lanes, _legend_anchor, _new_figure, _set_view
from coopcli.simulation.run import SimRun

CAV_COLOR = "#1f5fbf"
HDV_COLOR = "#f28e2b"
ZONE_COLOR = "#8b0000"


def _corners(x: np.ndarray, y: np.ndarray, h: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """(N, 4, 2) rectangle corners of vehicles centred at (x, y) with heading h [rad]."""
    c, s = np.cos(h), np.sin(h)
    # corner offsets in the vehicle frame: (+-L/2, +-W/2), counterclockwise from front-left
    lx = np.array([0.5, -0.5, -0.5, 0.5])[None, :] * length[:, None]
    ly = np.array([0.5, 0.5, -0.5, -0.5])[None, :] * width[:, None]
    px = x[:, None] + c[:, None] * lx - s[:, None] * ly
    py = y[:, None] + s[:, None] * lx + c[:, None] * ly
    return np.stack([px, py], axis=-1)


def _ranks(record: dict | None, n: int) -> dict[int, int]:
    """Slot -> rank in the priority set (number of CAVs that go before it) for constrained CAVs."""
    if not record:
        return {}
    bound = {m["cav"] for m in record.get("maneuvers", []) if m.get("constraints")}
    before = {i: 0 for i in bound}
    for i, j in record.get("priority", []):
        if j in before:
            before[j] += 1
        before.setdefault(i, before.get(i, 0))
    return {k: v for k, v in before.items() if k in bound and 0 <= k < n}


def check_animation_path(path: Path, *, speedup: float = 2.0, fps: int = 10) -> None:
    """An animation goes to a .gif, with a positive speed-up and frame rate (else a usage error)."""
    if Path(path).suffix.lower() != ".gif":
        raise UsageError("animations are written as .gif", path=str(path), where="--output")
    if not (np.isfinite(speedup) and speedup > 0):
        raise UsageError(f"must be positive, got {speedup}", where="--speedup")
    if fps <= 0:
        raise UsageError(f"must be positive, got {fps}", where="--fps")


def render_run(
    run: SimRun,
    scenario: ScenarioMap,
    path: Path,
    *,
    plan_log: list[dict] | None = None,
    speedup: float = 2.0,
    fps: int = 10,
    dpi: int = 80,
    run_id: str | None = None,
) -> int:
    """Write an animation of `run` to `path` (.gif); returns the number of frames.

    speedup: simulated seconds per real second; fps: frames per real second; run_id: shown in the title.
    """
    path = Path(path)
    check_animation_path(path, speedup=speedup, fps=fps)
    dt = float(np.median(np.diff(run.t))) if len(run.t) > 1 else 0.1
    every = max(int(round(speedup / fps / dt)), 1)
    frames = np.arange(0, len(run.t), every)

    fig, ax = _new_figure(dpi)
    m = scenario
    lo, hi = _bounds([m.center[None, :] - m.radius, m.center[None, :] + m.radius], margin=10.0)
    _set_view(ax, lo, hi)
    _draw_lanes(ax, m.lanes, arrow_spacing=1e9, zorder=1)
    ax.add_patch(Circle(tuple(m.center), m.radius, fill=False, ls=(0, (6, 4)), lw=0.8, ec="#777777", zorder=2))
    zones = PolyCollection([z.polygon for z in m.conflict_zones], facecolors=ZONE_COLOR, alpha=0.25, edgecolors="none", zorder=3)
    ax.add_collection(zones)
    _add_scale_bar(ax, float(np.max(hi - lo)))
    cars = PolyCollection([], edgecolors="black", linewidths=0.5, zorder=5)
    ax.add_collection(cars)
    title = ax.set_title("", fontsize=10, loc="left")
    fig.legend(handles=[Patch(fc=CAV_COLOR, ec="black", lw=0.5, label="CAV"), Patch(fc=HDV_COLOR, ec="black", lw=0.5, label="HDV"),
                        Patch(fc=ZONE_COLOR, alpha=0.25, ec="none", label="conflict zone"),
                        Line2D([], [], ls="none", marker="$0$", color="black", label="rank of a CAV bound\nby the maneuver\n(0 goes first)")],
               loc="upper left", bbox_to_anchor=_legend_anchor(fig), fontsize=8, frameon=False)
    meta = run.meta
    head = f"{meta.get('map', m.name)} · {meta.get('planner', '?')} · {100 * float(meta.get('cav_share', 0)):.0f} % CAVs · seed {meta.get('seed', '?')}"
    if run_id:
        head += f" · run {run_id}"
    labels: list = []
    log_t = np.array([r["t"] for r in plan_log]) if plan_log else np.zeros(0)

    def draw(k: int):
        for txt in labels:
            txt.remove()
        labels.clear()
        on = run.trip[k] >= 0
        corners = _corners(run.x[k, on], run.y[k, on], run.heading[k, on], run.length[on], run.width[on])
        cars.set_verts(list(corners))
        cars.set_facecolors(np.where(run.slot_is_cav[on], CAV_COLOR, HDV_COLOR))
        i = int(np.searchsorted(log_t, run.t[k], side="right")) - 1
        for slot, rank in _ranks(plan_log[i] if i >= 0 else None, len(on)).items():
            if on[slot]:
                labels.append(ax.text(run.x[k, slot], run.y[k, slot], str(rank), fontsize=7, color="white",
                                      ha="center", va="center", zorder=6, weight="bold"))
        title.set_text(f"{head}\nt = {run.t[k]:5.1f} s")
        return [cars, title, *labels]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    atomic_write(path, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi), keep_suffix=True)
    return len(frames)
