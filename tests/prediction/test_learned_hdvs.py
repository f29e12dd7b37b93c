"""With a learned driver model the predictor still moves each vehicle by its kind: the CAVs by exactly
the controller they run (THE step, the t_min the candidate sends), the HDVs by the learned MLPs
(external slots of the step whose acceleration is the driver's command in the world's state)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.mlp import MLP, MLPAcc, MLPGap
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES, Driver
from coopcli.prediction.rollout import NumpyCommands, predict
from coopcli.scene.index import build_scene_index
from coopcli.scene.interactions import build_interactions
from coopcli.scene.world import EXIT_MARGIN, leave_lines

from . import scenes as S
from .random_scenes import random_sets, random_state

_RNG = np.random.default_rng(3)
LEARNED = Driver(MLPAcc(MLP.random(len(ACC_FEATURE_NAMES), 1, _RNG)), MLPGap(MLP.random(len(GAP_FEATURE_NAMES), 1, _RNG)))
IDM_RULE = Driver(IDM(), RuleGapAcceptance())
MAPS = ("main-road", "roundabout-4", "t-junction")


def _scenes(name: str, n_scenes: int = 4):
    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(11)
    for _ in range(n_scenes):
        st = random_state(m, idx, rng, int(rng.integers(3, 9)))
        yield idx, st, random_sets(idx, st, rng, 4)


@pytest.mark.parametrize("name", MAPS)
def test_cavs_are_predicted_by_their_controller_whatever_the_hdv_model(name):
    for idx, st, sets in _scenes(name):
        cavs = dataclasses.replace(st, is_cav=np.ones(st.n, dtype=bool))
        a = predict(idx, cavs, sets, LEARNED)
        b = predict(idx, cavs, sets, IDM_RULE)
        assert a.t_min is not None
        assert np.array_equal(a.s, b.s) and np.array_equal(a.v, b.v) and np.array_equal(a.t_min, b.t_min)


@pytest.mark.parametrize("name", MAPS)
def test_hdvs_apply_the_learned_command_in_the_predicted_state(name):
    checked = 0
    for idx, st, sets in _scenes(name):
        hdv = st.valid & ~st.is_cav
        if not (hdv.any() and (st.valid & st.is_cav).any()):
            continue
        p = predict(idx, st, sets, LEARNED, keep_previous_for=0.0)
        inter = build_interactions(idx, st)
        hl = (0.5 * st.length).astype(np.float32)
        cmd = NumpyCommands(idx, inter, LEARNED, hl, st.length.astype(np.float32), st.valid,
                            np.rint(hl / idx.ds).astype(np.intp))
        ask = (inter.c_j_prio & ~inter.c_nc).reshape(-1, st.n, 1)
        in_scene = p.s <= leave_lines(idx, EXIT_MARGIN)[p.route][None, :, None]  # (B, N, T+1)
        for k in range(len(p.t) - 1):
            # (N, B); a vehicle that left the scene is seen by nobody (far past every line)
            s_k = np.where(in_scene[:, :, k], p.s[:, :, k], 1e9).T.astype(np.float32)
            v_k = p.v[:, :, k].T.astype(np.float32)
            acc, _ = cmd(s_k, v_k, np.zeros_like(ask), ask)
            sel = hdv[:, None] & in_scene[:, :, k].T  # (N, B)
            np.testing.assert_allclose(p.a[:, :, k].T[sel], acc[sel], rtol=0, atol=1e-5)
            checked += int(sel.sum())
    assert checked > 0


@pytest.mark.parametrize("name", MAPS)
def test_a_candidates_prediction_is_the_same_in_any_batch(name):
    # the learned HDVs' commands are memoised across the worlds of a batch (`exact._learned_commands`):
    # each candidate, predicted in a batch in either order, is bit for bit the candidate predicted alone
    for idx, st, sets in _scenes(name, n_scenes=6):
        rng = np.random.default_rng(st.n)
        batch = np.concatenate([sets, sets[rng.permutation(len(sets))], sets[:1]])  # repeats: the memo hits
        both = predict(idx, st, batch, LEARNED)
        rev = predict(idx, st, batch[::-1], LEARNED)
        for b in range(len(batch)):
            alone = predict(idx, st, batch[b:b + 1], LEARNED)
            for got in (both, rev):
                bb = b if got is both else len(batch) - 1 - b
                for f in ("s", "v", "a", "t_min"):
                    assert np.array_equal(getattr(got, f)[bb], getattr(alone, f)[0]), (b, f)
