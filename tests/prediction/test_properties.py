"""Invariants of the rollout over random scenes and consistent priority sets (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st_

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from coopcli.planning.constraints import rejected_sets
from coopcli.prediction.priority_sets import check_consistent
from coopcli.prediction.rollout import DT, KEEP_PREVIOUS_FOR, predict
from coopcli.scene.cav import CAVParams
from coopcli.scene.index import build_scene_index

from . import scenes as S
from .random_scenes import random_sets, random_state

_MAPS = {"crossing": S.crossing(), "merge": S.merge(), "roundabout": S.roundabout()}
for _name in ("main-road", "t-junction", "roundabout-4", "right-before-left", "narrowing"):
    _MAPS[_name] = S.shipped(_name)  # a missing shipped map is an error, not a map fewer
_INDEX = {k: build_scene_index(m) for k, m in _MAPS.items()}
DRIVER = Driver(IDM(), RuleGapAcceptance())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st_.sampled_from(sorted(_MAPS)), seed=st_.integers(0, 2**31 - 1), n=st_.integers(2, 8))
@example(name="crossing", seed=21788349, n=8)  # a CAV past halting for its new partner after the latency: rejected
# Known: a CAV that yields late (it refuses the ring vehicle's gap 4.8 m before its line at 6.1 m/s) brakes
# under its jerk limit and stands 0.1 m past the stop line, which counts as inside the zone while the
# prioritized CAV passes (no overlap). Found by the explore profile; docs/simulation.md, "Known limits".
@example(name="roundabout-4", seed=134216494, n=5).xfail(raises=AssertionError, reason="CAV stands 0.1 m past its line")
def test_rollouts_are_collision_free_and_deterministic(name, seed, n):
    m, idx = _MAPS[name], _INDEX[name]
    rng = np.random.default_rng(seed)
    state = random_state(m, idx, rng, n)
    sets = random_sets(idx, state, rng, 4)
    from coopcli.scene.interactions import build_interactions

    check_consistent(sets, state.is_cav, build_interactions(idx, state).conflicting)
    a = predict(idx, state, sets, DRIVER, horizon=10.0)
    # of the sets a planner may send: those no CAV rejects when it receives them (after the latency the
    # previous maneuver applies, here none, a CAV may be too close to halt for a new partner: that set
    # is never sent, `planning.planners` drops it)
    ok = ~rejected_sets(idx, state, sets, a, CAVParams(), int(round(KEEP_PREVIOUS_FOR / DT)), DT, None)
    # no two vehicles of conflicting routes inside one zone at the same time
    assert not a.zone_conflict[ok].any(), (name, seed, n, np.argwhere(a.zone_conflict[ok]))
    # no overlap of vehicle rectangles in 2D, on every map (the narrowing's opposing zones cover its
    # tapers since 7f7be47; with the zones of before, cars met inside the taper in ~half the scenes)
    assert not a.overlap[ok].any(), (name, seed, n, np.argwhere(a.overlap[ok]))
    assert not a.collision[ok].any()
    assert np.all(a.v >= 0) and np.all(np.diff(a.s, axis=-1) >= -1e-12)
    # identical inputs, identical results; and no cross-talk between candidates of one batch
    b = predict(idx, state, sets, DRIVER, horizon=10.0)
    for f in ("s", "v", "zone_entry_t", "cost", "unfulfilled", "order"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    c = predict(idx, state, sets[-1:], DRIVER, horizon=10.0)
    assert np.array_equal(c.s[0], a.s[-1])
