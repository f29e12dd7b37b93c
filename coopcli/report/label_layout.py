"""Text labels placed without overlap: greedy, in display coordinates, with leader lines.

Each label is tried at its anchor first, then at offsets on rings of growing radius around it; the
first position whose box (the text with its bbox patch, grown by a small pad) lies inside the axes
and meets no box placed before it, and no obstacle (markers, the scale bar), wins. A label that
moved off its anchor gets a thin leader line back to it. A label with no free position within the
search radius is left out and counted, so the picture never shows two labels on top of each other.

Boxes are measured with the figure's own renderer, so the layout holds for the figure's size and
dpi; `save_figure` saves at that dpi.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.text import Text

LABEL_GID = "coop-label"  # gid of every placed label (tests and callers find them by it)
PAD_PT = 1.0  # [pt] kept free around every label box
RING_STEP = 0.5  # [label heights] between two rings of candidate positions
MAX_SHIFT_IN = 1.1  # [in] farthest a label moves from its anchor
LEADER_COLOR = "#333333"
LEADER_WIDTH = 0.6  # [pt]


@dataclass(frozen=True)
class Label:
    """One label: text at (or near) an anchor [m, data coordinates], drawn with `style` (ax.text kwargs)."""

    xy: tuple[float, float]
    text: str
    style: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Placement:
    """What `place_labels` did: labels drawn (at their anchor or moved), left out (no free spot), out of view."""

    placed: int
    moved: int
    dropped: int
    outside: int


def text_box(t: Text, renderer) -> np.ndarray:
    """(4,) display box x0, y0, x1, y1 [px] of a text with its bbox patch, if any."""
    boxes = [t.get_window_extent(renderer)]
    patch = t.get_bbox_patch()
    if patch is not None:
        t.update_bbox_position_size(renderer)
        boxes.append(patch.get_window_extent(renderer))
    return np.array([min(b.x0 for b in boxes), min(b.y0 for b in boxes), max(b.x1 for b in boxes),
                     max(b.y1 for b in boxes)])


def label_boxes(ax: Axes) -> np.ndarray:
    """(L, 4) display boxes [px] of the labels `place_labels` drew in `ax`."""
    renderer = ax.figure.canvas.get_renderer()
    boxes = [text_box(t, renderer) for t in ax.texts if t.get_gid() == LABEL_GID]
    return np.array(boxes).reshape(-1, 4)


def overlapping_pairs(boxes: np.ndarray) -> list[tuple[int, int]]:
    """Index pairs (i < j) of display boxes (L, 4) whose interiors overlap."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    ox = (b[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < b[:, None, 2])
    oy = (b[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < b[:, None, 3])
    i, j = np.nonzero(np.triu(ox & oy, k=1))
    return list(zip(i.tolist(), j.tolist()))


def point_boxes(ax: Axes, xy: np.ndarray, radius_pt: float) -> np.ndarray:
    """(P, 4) display boxes [px] of markers of radius `radius_pt` [pt] at data points xy (P, 2)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if not len(xy):
        return np.zeros((0, 4))
    p = ax.transData.transform(xy)
    r = radius_pt * ax.figure.dpi / 72.0
    return np.column_stack([p - r, p + r])


def _candidates(w: float, h: float, max_shift: float) -> np.ndarray:
    """(C, 2) offsets [px] of a w x h box's centre: 0 first, then rings of growing radius."""
    step = max(RING_STEP * h, 1.0)
    out = [np.zeros((1, 2))]
    for r in np.arange(step, max_shift + 1e-9, step):
        # an ellipse as wide as the box is long, so side-by-side spots come up as early as stacked ones
        n = max(8, int(np.ceil(2 * np.pi * r / step)))
        a = np.arange(n) * 2 * np.pi / n + np.pi / 2  # starting above the anchor
        rx, ry = r * max(w / h, 1.0) ** 0.5, r
        out.append(np.column_stack([rx * np.cos(a), ry * np.sin(a)]))
    return np.vstack(out)


def place_labels(ax: Axes, labels: list[Label], *, obstacles: np.ndarray | None = None,
                 max_shift_in: float = MAX_SHIFT_IN, zorder: float = 9) -> Placement:
    """Draw `labels` in `ax` in the given order (earlier ones win their spot), none overlapping another.

    obstacles: (K, 4) display boxes [px] labels keep off. The axes' limits must be final.
    """
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    px_per_pt = fig.dpi / 72.0
    pad = PAD_PT * px_per_pt
    view = ax.get_window_extent(renderer)
    view = np.array([view.x0 + pad, view.y0 + pad, view.x1 - pad, view.y1 - pad])
    taken = [np.asarray(obstacles, float).reshape(-1, 4)] if obstacles is not None else []
    to_data = ax.transData.inverted()
    leaders: list[np.ndarray] = []
    placed = moved = dropped = outside = 0
    for lab in labels:
        anchor = ax.transData.transform(np.asarray(lab.xy, float))
        if not (view[0] <= anchor[0] <= view[2] and view[1] <= anchor[1] <= view[3]):
            outside += 1
            continue
        style = {"ha": "center", "va": "center", "zorder": zorder, **lab.style}
        t = ax.text(*lab.xy, lab.text, gid=LABEL_GID, **style)
        box = text_box(t, renderer) + np.array([-pad, -pad, pad, pad])
        w, h = box[2] - box[0], box[3] - box[1]
        cand = box[None, :] + np.tile(_candidates(w, h, max_shift_in * fig.dpi), 2)
        ok = (cand[:, 0] >= view[0]) & (cand[:, 1] >= view[1]) & (cand[:, 2] <= view[2]) & (cand[:, 3] <= view[3])
        if taken:
            t_all = np.vstack(taken)
            reach = cand.min(axis=0)[:2], cand.max(axis=0)[2:]  # only boxes within the search area matter
            t_all = t_all[(t_all[:, 2] > reach[0][0]) & (t_all[:, 0] < reach[1][0])
                          & (t_all[:, 3] > reach[0][1]) & (t_all[:, 1] < reach[1][1])]
            hit = ((cand[:, None, 0] < t_all[None, :, 2]) & (t_all[None, :, 0] < cand[:, None, 2])
                   & (cand[:, None, 1] < t_all[None, :, 3]) & (t_all[None, :, 1] < cand[:, None, 3]))
            ok &= ~hit.any(axis=1)
        free = np.flatnonzero(ok)
        if not len(free):
            t.remove()
            dropped += 1
            continue
        c = cand[free[0]]
        shift = c[:2] - box[:2]
        if np.any(shift != 0):
            t.set_position(to_data.transform(anchor + shift))
            inner = c + np.array([pad, pad, -pad, -pad])
            if not (inner[0] <= anchor[0] <= inner[2] and inner[1] <= anchor[1] <= inner[3]):
                end = np.clip(anchor, inner[:2], inner[2:])  # the box's nearest point to the anchor
                leaders.append(to_data.transform(np.array([anchor, end])))
            moved += 1
        taken.append(c[None, :])
        placed += 1
    if leaders:
        ax.add_collection(LineCollection(leaders, colors=LEADER_COLOR, linewidths=LEADER_WIDTH, zorder=zorder - 0.5))
    return Placement(placed, moved, dropped, outside)
