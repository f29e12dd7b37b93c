"""coop's own ScenarioMap as a SUMO net: plain XML nodes, edges and connections, then netconvert.

Every lane the routes use outside a junction becomes a one-lane SUMO edge whose shape is the lane's
centreline; every junction lane (chain) of a route becomes the `shape` of the connection between
the lanes before and after it, so SUMO's internal lanes follow coop's junction paths and netconvert
computes the foes of each connection from those shapes. Nodes are the lane ends joined by
successor links (one node per junction). Right of way: the node type is `right_before_left` in a
right-before-left scene, else `priority`; each approach edge's priority is the balance of coop's
priority pairs (+1 for each pair its routes win, -1 for each they lose), so SUMO's main road is
coop's. Coordinates are those of the source file (map + frame.offset), as with netconvert's
OpenDRIVE import, so `SumoNet.offset` has the same meaning for both.

Not expressible: a lane both directions share (a narrowing's `opposite_of` lanes): SUMO lanes
have one direction, so such scenes are refused (`SumoMapError`).
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from shapely.geometry import MultiPoint

from coopcli.map.scenario import ScenarioMap
from coopcli.simulation.sumo.env import binary

PLAIN_VERSION = 2  # of the writer (enters the cache key)
NODE_PAD = 0.05  # [m] a node's shape is the hull of its lane ends grown by this (a straight joint has no area)


def edge_id(lane_id: str) -> str:
    """SUMO edge id of a coop lane id ('1/0/-1' -> 'L1_0_-1'; '~' of a reversed lane -> 'r')."""
    return "L" + lane_id.replace("/", "_").replace("~", "r").replace(" ", "_")


def _fmt(xy: np.ndarray) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in xy)


def _dedupe(xy: np.ndarray) -> np.ndarray:
    """Drop consecutive points closer than 1 cm (netconvert rejects zero-length pieces)."""
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=1) > 0.01
    return xy[keep]


class _Union:
    def __init__(self):
        self.parent: dict = {}

    def find(self, a):
        self.parent.setdefault(a, a)
        while self.parent[a] != a:
            self.parent[a] = self.parent[self.parent[a]]
            a = self.parent[a]
        return a

    def join(self, a, b):
        self.parent[self.find(a)] = self.find(b)


def junction_lanes(m: ScenarioMap, split: frozenset[str] = frozenset()) -> dict[str, bool]:
    """Route lane id -> whether it becomes part of a SUMO connection: a junction lane between two
    normal lanes on every route using it. A junction lane where a route starts or ends, and every
    lane of the junctions in `split`, is an edge of its own."""
    lanes = {ln.id: ln for ln in m.lanes}
    out = {lid: lanes[lid].junction_id is not None for r in m.routes for lid in r.lane_ids}
    for r in m.routes:
        out[r.lane_ids[0]] = out[r.lane_ids[-1]] = False
    return {lid: j and lanes[lid].junction_id not in split for lid, j in out.items()}


def split_candidates(m: ScenarioMap, net, split: frozenset[str]) -> frozenset[str]:
    """Junction ids next to the route samples that lie beyond the tolerance in `net` (a SumoNet):
    the junction the sample is in, or the junctions at both ends of the normal lane it is on."""
    lanes = {ln.id: ln for ln in m.lanes}
    out: set[str] = set()
    for rm in net.routes:
        r = m.routes[rm.route]
        for s in rm.off_s:
            i = int(np.clip(np.searchsorted(r.s, s, side="right") - 1, 0, len(r.s) - 1))
            k = int(r.lane_index[i])
            for j in (k - 1, k, k + 1):
                if 0 <= j < len(r.lane_ids) and lanes[r.lane_ids[j]].junction_id is not None:
                    out.add(lanes[r.lane_ids[j]].junction_id)
    return frozenset(out - split)


def route_edges(m: ScenarioMap, r: int, split: frozenset[str] = frozenset()) -> tuple[str, ...]:
    """The SUMO edges of route r in the plain net: its lanes outside the junction chains."""
    is_j = junction_lanes(m, split)
    return tuple(edge_id(lid) for lid in m.routes[r].lane_ids if not is_j[lid])


def plain_xml(m: ScenarioMap, split: frozenset[str] = frozenset()) -> tuple[str, str, str]:
    """(nodes, edges, connections) plain XML of the scene's route lanes (raises SumoMapError)."""
    from coopcli.simulation.sumo.network import SumoMapError

    lanes = {ln.id: ln for ln in m.lanes}
    used = {lid for r in m.routes for lid in r.lane_ids}
    shared = sorted(lid for lid in used if lanes[lid].opposite_of is not None or lid.endswith("~"))
    if shared:
        raise SumoMapError(f"scene '{m.name}': lane {shared[0]} is driven in both directions (a narrowing): "
                           "SUMO lanes have one direction, so the SUMO co-simulation cannot run this scene")
    off = np.asarray(m.frame.offset, dtype=float)
    is_j = junction_lanes(m, split)
    # each route's lanes split into normal lanes and the junction chains between them
    conns: dict[tuple[str, str], list[str]] = {}
    for r in m.routes:
        ids = list(r.lane_ids)
        k = 0
        while k < len(ids):
            j = k + 1
            while j < len(ids) and is_j[ids[j]]:
                j += 1
            if j < len(ids):
                conns.setdefault((ids[k], ids[j]), ids[k + 1:j])
            k = j
    normal = sorted(lid for lid in used if not is_j[lid])
    # nodes: lane ends joined where a route goes on; one node per junction
    uf = _Union()
    for lid in normal:
        uf.find(("start", lid))
        uf.find(("end", lid))
    for (a, b), via in conns.items():
        uf.join(("end", a), ("start", b))
        if via:
            uf.join(("end", a), ("junction", lanes[via[0]].junction_id))
    groups: dict = {}
    rims: dict = {}  # node -> the cross-sections of its lane ends (points at +-half the width)
    for lid in normal:
        c, w = lanes[lid].centerline, lanes[lid].width
        for end, k, d in (("start", 0, c[1] - c[0]), ("end", -1, c[-1] - c[-2])):
            key = uf.find((end, lid))
            groups.setdefault(key, []).append(c[k])
            nrm = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
            rims.setdefault(key, []).extend([c[k] + 0.5 * w[k] * nrm, c[k] - 0.5 * w[k] * nrm])
    node_of = {key: f"n{i}" for i, key in enumerate(sorted(groups, key=str))}
    # edge priorities from coop's right of way: balance of won and lost priority pairs of the approach lane
    route_by_id = {r.id: r for r in m.routes}
    score = {lid: 0 for lid in normal}

    def approach(route_id: str, s: float) -> str | None:
        r = route_by_id[route_id]
        i = int(np.clip(np.searchsorted(r.s, s, side="right") - 1, 0, len(r.s) - 1))
        for k in range(int(r.lane_index[i]), -1, -1):
            if not is_j[r.lane_ids[k]]:
                return r.lane_ids[k]
        return None

    for z in m.conflict_zones:
        stop = {zr.route_id: zr.s_stop for zr in z.routes}
        for p in z.priority:
            hi, lo = approach(p.high, stop[p.high]), approach(p.low, stop[p.low])
            if hi is not None and lo is not None and hi != lo:
                score[hi] += 1
                score[lo] -= 1
    node_type = "right_before_left" if m.kind.value == "right_before_left" else "priority"
    nodes = ['<nodes>']
    for key, name in node_of.items():
        x, y = np.mean(groups[key], axis=0) + off
        # the junction's shape: the hull of its lane ends, so netconvert does not cut coop's lanes back
        hull = MultiPoint([tuple(q) for q in rims[key]]).convex_hull.buffer(NODE_PAD)
        ring = np.asarray(hull.exterior.coords)[:-1] + off
        nodes.append(f'  <node id="{name}" x="{x:.3f}" y="{y:.3f}" type="{node_type}" shape="{_fmt(ring)}"/>')
    nodes.append('</nodes>')
    edges = ['<edges>']
    for lid in normal:
        ln = lanes[lid]
        shape = _dedupe(np.asarray(ln.centerline, dtype=float) + off)
        if len(shape) < 2:
            raise SumoMapError(f"lane {lid} of '{m.name}' is shorter than 1 cm")
        speed = ln.speed_limit if ln.speed_limit else 13.89
        edges.append(f'  <edge id={quoteattr(edge_id(lid))} from="{node_of[uf.find(("start", lid))]}" '
                     f'to="{node_of[uf.find(("end", lid))]}" numLanes="1" speed="{speed:.3f}" '
                     f'width="{float(np.mean(ln.width)):.2f}" priority="{score[lid]}" '
                     f'shape="{_fmt(shape)}" spreadType="center"/>')
    edges.append('</edges>')
    cons = ['<connections>']
    for (a, b), via in sorted(conns.items()):
        attrs = f'from={quoteattr(edge_id(a))} to={quoteattr(edge_id(b))} fromLane="0" toLane="0"'
        if via:
            pts = np.concatenate([lanes[v].centerline for v in via]) + off
            pts = np.concatenate([lanes[a].centerline[-1:] + off, pts, lanes[b].centerline[:1] + off])
            attrs += f' shape="{_fmt(_dedupe(pts))}"'
        cons.append(f'  <connection {attrs}/>')
    cons.append('</connections>')
    return "\n".join(nodes) + "\n", "\n".join(edges) + "\n", "\n".join(cons) + "\n"


def netconvert_plain(m: ScenarioMap, out_dir: Path | None = None, split: frozenset[str] = frozenset()) -> Path:
    """The scene as a SUMO net written from its own lanes (cached by the plain files' hash)."""
    from coopcli.simulation.sumo.network import SumoMapError, _env

    nod, edg, con = plain_xml(m, split)
    digest = hashlib.sha256(repr((PLAIN_VERSION, nod, edg, con)).encode()).hexdigest()[:16]
    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "coop-sumo-nets")
    out_dir.mkdir(parents=True, exist_ok=True)
    net = out_dir / f"{m.name}-plain-{digest}.net.xml"
    if net.is_file():
        return net
    work = Path(tempfile.mkdtemp(dir=out_dir, prefix=f"{m.name}-plain-"))  # own files per process
    files = {}
    for ext, text in (("nod", nod), ("edg", edg), ("con", con)):
        files[ext] = work / f"scene.{ext}.xml"
        files[ext].write_text(text)
    tmp = work / "scene.net.xml"
    # --no-turnarounds: coop's routes never turn; the net keeps only the connections the routes use
    proc = subprocess.run([str(binary("netconvert")), "-n", str(files["nod"]), "-e", str(files["edg"]),
                           "-x", str(files["con"]), "-o", str(tmp), "--no-turnarounds", "true",
                           "--no-warnings", "true", "--junctions.join", "false", "--geometry.remove", "false",
                           "--offset.disable-normalization", "false"],
                          capture_output=True, text=True, env=_env())
    try:
        if proc.returncode != 0 or not tmp.is_file():
            raise SumoMapError(f"netconvert failed on the plain net of '{m.name}': {proc.stderr.strip()[-500:]}")
        tmp.replace(net)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return net
