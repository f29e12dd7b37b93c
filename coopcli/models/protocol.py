"""The driver-model protocol and the feature values it is called with.

A driver model gives every vehicle of every batch element an acceleration from `AccFeatures`
and decides, for every (vehicle, conflicting vehicle) entry, whether a gap is accepted from
`GapFeatures`. Features are computed in one place (`coopcli.scene.features`) for the
rollout and for label extraction; the models only see these values.

Masked entries ("no leader", "no stop line ahead", "no conflicting vehicle") carry a mask and a
documented neutral fill value (`D_CAP` metres, see `AccFeatures.matrix`) so that networks get
finite inputs; the masks, not the fill values, are the truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

D_CAP = 100.0  # [m] distance fed to a network when there is nothing ahead (and max. look-ahead)

ACC_FEATURE_NAMES = (
    "d_stop",  # [m] front bumper to the stop line the gap decision refers to (next one ahead)
    "v",  # [m/s]
    "v_max",  # [m/s] speed limit at the vehicle
    "heading_change",  # [rad] max |heading(s') - heading(s)| for s' in [s, s + 100 m]
    "d_lead",  # [m] bumper-to-bumper gap to the leader
    "v_lead",  # [m/s]
    "must_stop",  # 1.0 when the gap decision is "stop at d_stop", else 0.0
    "v_conf",  # [m/s] closest conflicting vehicle (smallest d_stop_conf) not yet past the zone
    "d_stop_conf",  # [m] its front bumper to its stop line (0 when inside)
)
GAP_FEATURE_NAMES = ("d_targ_i", "v_i", "d_stop_j", "v_j")  # the paper's MLP_gap inputs
# MLP_gap input sets by name (`coop train gap --inputs`): the paper's four, or with the follow-up
# flag (1.0 when i's leader is inside the zone, so i would follow it into the same gap: the
# follow-up headway of gap-acceptance theory, which the critical-gap rule uses too)
GAP_INPUT_SETS = {"paper": GAP_FEATURE_NAMES, "follow-up": (*GAP_FEATURE_NAMES, "follow_up")}


@dataclass(frozen=True)
class AccFeatures:
    """Inputs of the acceleration model, all of one shape (the rollout's is (N, B): vehicle, batch).

    has_stop / has_lead / has_conf: masks of d_stop, d_lead+v_lead, v_conf+d_stop_conf.
    d_halt: distance [m] to the line the vehicle must halt at, a huge value (>= 1e8) where the gap
    decision is "go" (so that min(d_halt, d_lead) picks the binding obstacle without a mask);
    d_lead is huge where there is no leader, too. Not a network input.
    """

    d_stop: np.ndarray
    v: np.ndarray
    v_max: np.ndarray
    heading_change: np.ndarray
    d_lead: np.ndarray
    v_lead: np.ndarray
    must_stop: np.ndarray
    v_conf: np.ndarray
    d_stop_conf: np.ndarray
    has_stop: np.ndarray
    has_lead: np.ndarray
    has_conf: np.ndarray
    d_halt: np.ndarray | None = None

    def matrix(self) -> np.ndarray:
        """(..., 9) float in the order of ACC_FEATURE_NAMES, masked entries filled:
        d_stop, d_lead, d_stop_conf -> D_CAP; v_lead -> v_max; v_conf -> 0. dtype of v."""
        dt = np.result_type(self.v.dtype, np.float32)
        return np.stack(
            [
                np.where(self.has_stop, np.minimum(self.d_stop, D_CAP), D_CAP),
                self.v,
                self.v_max,
                self.heading_change,
                np.where(self.has_lead, np.minimum(self.d_lead, D_CAP), D_CAP),
                np.where(self.has_lead, self.v_lead, self.v_max),
                self.must_stop.astype(dt),
                self.v_conf * self.has_conf,
                np.where(self.has_conf, np.minimum(self.d_stop_conf, D_CAP), D_CAP),
            ],
            axis=-1,
        ).astype(dt, copy=False)


@dataclass(frozen=True)
class GapFeatures:
    """Inputs of the gap decision of vehicle i toward prioritized vehicle j.

    Per-entry arrays (K, N, B) (the rollout's layout: entry [k, i, b] is i's k-th conflict entry,
    a vehicle j and a zone, in batch element b); v_i and follow_up are per vehicle, (N, B), and
    broadcast against them. d_targ_i: i's front
    bumper to its target line [m]; v_i [m/s]; d_stop_j: j's front to its stop line [m] (<= 0
    once inside); v_j [m/s]. d_stop_i: i's front to its stop line (used by the rule, not by
    MLP_gap). follow_up: i's leader is inside the zone now, so the follow-up time applies.
    valid: the entries whose decision is asked for (a model may skip the others; their result
    is ignored).
    """

    d_targ_i: np.ndarray
    v_i: np.ndarray
    d_stop_j: np.ndarray
    v_j: np.ndarray
    d_stop_i: np.ndarray
    follow_up: np.ndarray
    valid: np.ndarray

    def matrix(self, rows: np.ndarray | None = None, names: tuple[str, ...] = GAP_FEATURE_NAMES) -> np.ndarray:
        """(..., F) float over the full entry shape, or (k, F) for the entries where the bool mask
        `rows` (entry shape) is True; columns `names`, one of GAP_INPUT_SETS (follow_up as 0.0 / 1.0)."""
        dt = np.result_type(self.v_j.dtype, np.float32)
        if tuple(names) not in GAP_INPUT_SETS.values():
            raise ValueError(f"unknown MLP_gap inputs {list(names)}; known: {[list(v) for v in GAP_INPUT_SETS.values()]}")
        base = [self.d_targ_i, self.v_i, np.minimum(self.d_stop_j, D_CAP), self.v_j]
        if "follow_up" in names:  # every input set is the paper's four, then optionally the flag
            base.append(np.asarray(self.follow_up, dtype=dt))
        cols = np.broadcast_arrays(*base)
        if rows is not None:
            cols = [c[rows] for c in cols]
        return np.stack(cols, axis=-1).astype(dt, copy=False)


ALL_ACC_INPUTS = frozenset(ACC_FEATURE_NAMES)
ALL_GAP_INPUTS = frozenset((*GAP_FEATURE_NAMES, "d_stop_i", "follow_up", "valid"))


def model_inputs(model: object, default: frozenset[str]) -> frozenset[str]:
    """The feature names a model reads (its optional `inputs` attribute; default: all). The
    extraction may leave the others as masked zeros, which saves work in the rollout."""
    return frozenset(getattr(model, "inputs", default))


@runtime_checkable
class AccelModel(Protocol):
    def accel(self, f: AccFeatures) -> np.ndarray:
        """Acceleration [m/s^2], the shape of the feature arrays."""
        ...


@runtime_checkable
class GapModel(Protocol):
    def accept_gap(self, g: GapFeatures) -> np.ndarray:
        """True where i accepts the gap in front of j, bool of the per-entry shape."""
        ...


@runtime_checkable
class DriverModel(AccelModel, GapModel, Protocol):
    """What the rollout drives every vehicle with."""


@dataclass(frozen=True)
class Driver:
    """A driver model made of an acceleration model and a gap model (e.g. IDM + MLP_gap)."""

    acc: AccelModel
    gap: GapModel

    @property
    def acc_inputs(self) -> frozenset[str]:
        return model_inputs(self.acc, ALL_ACC_INPUTS)

    @property
    def gap_inputs(self) -> frozenset[str]:
        return model_inputs(self.gap, ALL_GAP_INPUTS)

    def accel(self, f: AccFeatures) -> np.ndarray:
        return self.acc.accel(f)

    def accept_gap(self, g: GapFeatures) -> np.ndarray:
        return self.gap.accept_gap(g)
