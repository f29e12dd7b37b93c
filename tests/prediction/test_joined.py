"""`predict_joined`: several scenes' predictions in one roll equal each scene's `predict` alone."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from coopcli.prediction.joined import PredictCall, predict_joined
from coopcli.prediction.rollout import Prediction, predict
from coopcli.scene.index import build_scene_index

from . import scenes as S
from .random_scenes import random_sets, random_state

IDM_RULE = Driver(IDM(), RuleGapAcceptance())
MAPS = ("main-road", "t-junction", "roundabout-4", "right-before-left", "narrowing")


def assert_same(a: Prediction, b: Prediction) -> None:
    for f in fields(Prediction):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if x is None or y is None:
            assert x is None and y is None, f.name
            continue
        assert x.shape == y.shape and x.dtype == y.dtype, f.name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name


def calls_of(name: str, seed: int, k: int) -> tuple:
    """k random scenes of one map with 1-6 candidates each, half of them with a previous plan whose
    t_min drifted a little (as the simulator's next cycle sees them)."""
    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(seed)
    calls = []
    for c in range(k):
        st = random_state(m, idx, rng, int(rng.integers(2, 11)))
        sets = random_sets(idx, st, rng, int(rng.integers(1, 7)))
        if c % 2:
            prev = sets[int(rng.integers(0, len(sets)))]
            first = predict(idx, st, prev[None], IDM_RULE, horizon=12.0, dt=0.1)
            tm = first.t_min[0] + rng.normal(0.0, 1e-3, first.t_min[0].shape)  # -inf stays -inf
            calls.append(PredictCall(st, sets, previous_set=prev, previous_order=first.order[0], previous_t_min=tm))
        else:
            calls.append(PredictCall(st, sets))
    return idx, calls


@pytest.mark.parametrize("name", MAPS)
@pytest.mark.parametrize("keep", [0.0, 1.0])
def test_every_joined_prediction_is_the_prediction_alone(name, keep):
    for seed in range(3):
        idx, calls = calls_of(name, 100 * seed + int(keep), 5)
        joined = predict_joined(idx, calls, IDM_RULE, horizon=12.0, dt=0.1, keep_previous_for=keep)
        for c, p in zip(calls, joined):
            alone = predict(idx, c.state, c.sets, IDM_RULE, horizon=12.0, dt=0.1, keep_previous_for=keep,
                            previous_set=c.previous_set, previous_order=c.previous_order,
                            previous_t_min=c.previous_t_min)
            assert_same(alone, p)


def test_a_scene_repeated_is_predicted_alike_in_every_block():
    """The same scene twice in one roll: neither copy sees the other (they would collide)."""
    idx, calls = calls_of("t-junction", 7, 1)
    one = predict_joined(idx, calls, IDM_RULE, horizon=12.0, dt=0.1)[0]
    a, b = predict_joined(idx, calls * 2, IDM_RULE, horizon=12.0, dt=0.1)
    assert_same(one, a)
    assert_same(one, b)
