"""SceneState validation, SceneIndex lookups, shared paths and the 2D collision check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_

from coopcli.geometry.rectangles import corners, overlap, pair_overlap, pair_overlap_blocks, pairwise_overlap
from coopcli.geometry.polyline import project, wrap_angle
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state

from . import scenes as S


def test_state_validation():
    st = make_state([0, 1], [10.0, 20.0], [5.0, 0.0], 2)
    assert st.validate(2) is st
    with pytest.raises(ValueError, match="v and t_slow"):
        make_state([0], [10.0], [-1.0], 2)
    with pytest.raises(ValueError, match="exactly one"):
        make_state([0], [10.0], [1.0], 2, candidate_routes=np.ones((1, 2), bool))
    with pytest.raises(ValueError, match="among its candidate"):
        make_state([0], [10.0], [1.0], 2, is_cav=False, candidate_routes=np.array([[False, True]]))
    with pytest.raises(ValueError, match="nc lists"):
        make_state([0, 1], [1.0, 2.0], [1.0, 1.0], 2, is_cav=[True, False], nc=[[False, True], [False, False]])
    with pytest.raises(ValueError, match="route index"):
        make_state([3], [1.0], [1.0], 2, candidate_routes=np.zeros((1, 2), bool))


def test_pose_follows_the_route():
    m = S.crossing()
    idx = build_scene_index(m)
    xy, h = idx.pose(np.array([0, 1]), np.array([100.0, 150.0]))
    assert np.allclose(xy, [[0.0, 0.0], [0.0, 50.0]], atol=1e-6)
    assert np.allclose(h, [0.0, np.pi / 2], atol=1e-6)
    # beyond the end the route goes on straight
    xy, _ = idx.pose(np.array([0]), np.array([210.0]))
    assert np.allclose(xy, [[110.0, 0.0]], atol=1e-6)


def test_shared_paths_of_a_merge_and_a_diverge():
    m = S.merge()
    idx = build_scene_index(m)
    rid = m.route_index()
    a, b = rid["main"], rid["side"]
    assert idx.sh_valid[a, b, 0] and idx.sh_valid[b, a, 0]
    # side at s is main at s + off on the shared lane
    assert idx.sh_off[a, b, 0] == pytest.approx(-idx.sh_off[b, a, 0])
    xy_b, _ = idx.pose(np.array([b]), np.array([150.0]))
    xy_a, _ = idx.pose(np.array([a]), np.array([150.0 + idx.sh_off[a, b, 0]]))
    assert np.allclose(xy_a, xy_b, atol=0.3)
    assert idx.conflict[0, a, b]
    d = build_scene_index(S.same_entry())
    assert d.sh_valid[0, 1, 0] and d.sh_hi[0, 1, 0] >= 100.0 and d.sh_hi[0, 1, 0] < 110.0
    assert not d.conflict.size


def test_where_a_route_runs_on_another_one_s_lane_a_stretch_maps_it_there():
    # on a roundabout the connecting roads of one junction overlap and a U-turn meets the same route
    # twice on the ring: every point of b on a's lane (close, same heading) is in some stretch, at a's point
    m = S.shipped("real/opendd/rdb1")
    idx = build_scene_index(m)
    n_two = 0
    for a, ra in enumerate(m.routes):
        for b, rb in enumerate(m.routes):
            pts, s_b = rb.centerline[::4], rb.s[::4]
            s_a, lat = project(ra.centerline, ra.s, pts)
            dh = np.abs(wrap_angle(np.interp(s_a, ra.s, np.unwrap(ra.heading)) - rb.heading[::4]))
            lane = (np.abs(lat) < 0.3) & (dh < 0.2) & (s_a > 1.0) & (s_a < ra.length - 1.0)
            on, pos = idx.on_path(a, b, s_b)
            xy, _ = idx.pose(np.full(pos.shape, a), pos)
            hit = on & (np.hypot(*(xy - pts[:, None, :]).transpose(2, 0, 1)) < 0.5)
            assert hit[lane].any(axis=1).all(), (ra.id, rb.id, s_b[lane & ~hit.any(axis=1)])
            n_two += idx.sh_valid[a, b].sum() > 1
    assert n_two >= 2
    rid = m.route_index()
    a, b = rid["E2-X2"], rid["E3-X3"]
    assert np.allclose(sorted(idx.sh_off[a, b]), [-61.9, 22.9], atol=0.1)


def test_routes_of_one_entry_share_one_stretch_their_start():
    # route choice and perception read slot 0 only: on every shipped map, real ones too
    for path in sorted(S.MAPS.glob("**/*.json")):
        idx = build_scene_index(S.shipped(path.relative_to(S.MAPS).with_suffix("").as_posix()))
        same = idx.entry[:, None] == idx.entry[None, :]
        assert not (same & (idx.sh_valid[..., 1:].sum(axis=-1) > 0)).any(), path
        assert np.all(idx.sh_lo[..., 0][same] <= 1.0), path


def test_rectangle_overlap_cases():
    c = np.array([0.0, 0.0])
    assert overlap(c, 0.0, 4.0, 2.0, np.array([3.9, 0.0]), 0.0, 4.0, 2.0)
    assert not overlap(c, 0.0, 4.0, 2.0, np.array([4.1, 0.0]), 0.0, 4.0, 2.0)
    assert not overlap(c, 0.0, 4.0, 2.0, np.array([0.0, 2.1]), 0.0, 4.0, 2.0)
    # a car rotated 45 degrees: corner-to-side contact along the diagonal
    r = 0.5 * np.hypot(4.0, 2.0)
    assert not overlap(c, 0.0, 4.0, 2.0, np.array([2.0 + r + 0.05, 0.0]), np.pi / 4, 4.0, 2.0)
    assert overlap(c, 0.0, 4.0, 2.0, np.array([2.0 + 1.5, 0.0]), np.pi / 4, 4.0, 2.0)
    # crossing T: perpendicular cars whose bounding circles overlap but the boxes do not
    assert not overlap(c, 0.0, 4.5, 1.8, np.array([3.2, 2.5]), np.pi / 2, 4.5, 1.8)


@settings(max_examples=200, deadline=None)
@given(x=st_.floats(-6, 6), y=st_.floats(-6, 6), h=st_.floats(-np.pi, np.pi))
def test_sat_agrees_with_polygon_intersection(x, y, h):
    shapely = pytest.importorskip("shapely.geometry")
    a = corners(np.zeros(2), 0.3, 4.5, 1.8)
    b = corners(np.array([x, y]), h, 4.0, 2.0)
    pa, pb = shapely.Polygon(a), shapely.Polygon(b)
    inter = pa.intersection(pb).area
    got = bool(overlap(np.zeros(2), 0.3, 4.5, 1.8, np.array([x, y]), h, 4.0, 2.0))
    if inter > 1e-6:
        assert got
    elif pa.distance(pb) > 1e-6:
        assert not got


def test_pairwise_overlap_is_symmetric_and_masked():
    center = np.array([[[0.0, 0.0], [3.0, 0.0], [50.0, 0.0]]])
    heading = np.zeros((1, 3))
    out = pairwise_overlap(center, heading, np.full(3, 4.5), np.full(3, 1.8))
    assert out.shape == (1, 3, 3)
    assert out[0, 0, 1] and out[0, 1, 0] and not out[0, 0, 2] and not out[0].diagonal().any()
    out = pairwise_overlap(center, heading, np.full(3, 4.5), np.full(3, 1.8), valid=np.array([True, False, True]))
    assert not out.any()


@pytest.mark.parametrize("seed", range(5))
def test_block_prefilter_finds_every_hit(seed):
    """pair_overlap_blocks (bounding boxes per block first) reports exactly pair_overlap's hits, also
    for rectangles at the very edge of their bounding circles (float32, as the predictor's poses)
    and for blocks that do not divide the samples (a shorter last block)."""
    rng = np.random.default_rng(seed)
    n, k, block = 12, 20, 7
    x = (rng.uniform(0, 30, (n, k, 1)) + rng.normal(0, 2, (n, k, block))).astype(np.float32)
    y = (rng.uniform(0, 30, (n, k, 1)) + rng.normal(0, 2, (n, k, block))).astype(np.float32)
    length, width = np.full(n, 4.5), np.full(n, 1.8)
    x[1], y[1] = x[0] + np.float32(np.hypot(4.5, 1.8)), y[0]  # circles just touching
    h = rng.uniform(-np.pi, np.pi, (n, k, block)).astype(np.float32)
    valid = rng.uniform(size=n) < 0.9
    x, y, h = (a.reshape(n, k * block) for a in (x, y, h))
    hit, ia, ib = pair_overlap(x, y, h, length, width, valid)
    for blk in (block, 3 * block - 2, k * block + 5):  # 140 samples: 20 blocks of 7, 7 of 19 + 7, one
        p, ll, ja, jb = pair_overlap_blocks(x, y, h, length, width, valid, blk)
        assert np.array_equal(ia, ja) and np.array_equal(ib, jb)
        assert hit.any() and np.array_equal(np.stack(np.nonzero(hit)), np.stack([p, ll]))
