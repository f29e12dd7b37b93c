"""Urgency for HEUR: u_i = MLP_urg(d_stop, v, n_lead, n_foll), higher urgency goes first.

Features of vehicle i (DESIGN.md; where the paper is silent, the choices below):
* d_stop [m]: front bumper to the stop line of i's next conflict zone (the first zone on its route
  whose target line is ahead of the front; negative inside it, as `arrival_times`), capped at
  `D_STOP_CAP`; a vehicle with no zone ahead gets the cap (it is never in a conflicting pair).
* v [m/s].
* n_lead: vehicles ahead of i on its path (any route that runs on i's lanes there, see
  `SceneIndex.sh_*`) whose rear has not yet passed that zone's stop line (the queue before it).
* n_foll: vehicles behind i on its path (the queue that waits with it).

An urgency function is any callable `PlanningProblem -> (N,) float`; `MLPUrgency` is the learned
one, loaded from a model folder (`model.safetensors` + `model.json`, no pickle; kind "urgency").
`coopcli.models.model_files` reads only the driver models (gap/acc), so the urgency model has its
own small reader/writer here in the same format (same file names, format tag and version).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopcli.models.mlp import MLP
from coopcli.models.model_files import ModelFileError, read_mlp_files, write_mlp_files
from coopcli.planning.problem import PlanningProblem
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState
from coopcli.shipped import models_dir

FEATURE_NAMES = ("d_stop", "v", "n_lead", "n_foll")
D_STOP_CAP = 150.0  # [m] d_stop beyond this (or no zone ahead) is fed as the cap (scenes are ~100 m)
KIND = "urgency"

UrgencyFn = Callable[[PlanningProblem], np.ndarray]


def urgency_features(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """x (N, 4) float: d_stop [m], v [m/s], n_lead, n_foll of every vehicle (invalid slots: zeros)."""
    valid = st.valid
    hl = 0.5 * st.length
    front = st.s + hl
    stop = idx.next_stop(st.route, front)  # (N,) stop line of the next zone
    d_stop = np.minimum(stop - front, D_STOP_CAP)
    n_lead, n_foll = idx.queues(st.route, st.s, hl, stop, valid)
    x = np.stack([d_stop, st.v, n_lead, n_foll], axis=1).astype(float)
    return np.where(valid[:, None], x, 0.0)


@dataclass(frozen=True)
class MLPUrgency:
    """The learned urgency: net (4 -> 16 -> 16 -> 1, tanh) on FEATURE_NAMES, output u [s]
    (trained so that u_i - u_j ~ L(j first) - L(i first), see `coopcli.experiments.urgency_data`)."""

    net: MLP

    def __post_init__(self) -> None:
        if self.net.n_in != len(FEATURE_NAMES) or self.net.weights[-1].shape[1] != 1:
            raise ValueError(f"MLP_urg maps {len(FEATURE_NAMES)} inputs to 1 output")

    def of_features(self, x: np.ndarray) -> np.ndarray:
        """(..., 4) -> (...,) float64."""
        return self.net(x)[..., 0].astype(float)

    def __call__(self, problem: PlanningProblem) -> np.ndarray:
        return self.of_features(urgency_features(problem.index, problem.state))


def save_urgency_model(out_dir: Path, net: MLP, meta: dict) -> None:
    """Write `model.safetensors` (w0, b0, w1, ...) and `model.json` (each atomically)."""
    write_mlp_files(out_dir, net, {
        "kind": KIND,
        "features": list(FEATURE_NAMES),
        "output": "urgency u [s] (higher goes first)",
        **meta,
    })


def load_urgency_model(model_dir: Path) -> tuple[MLPUrgency, dict]:
    """Read an urgency model folder (no pickle, no torch): (MLPUrgency, model.json). ModelFileError
    on missing or inconsistent files."""
    net, meta = read_mlp_files(model_dir, {KIND: (FEATURE_NAMES,)}, "coop train urgency")
    try:
        model = MLPUrgency(net)
    except ValueError as e:
        raise ModelFileError(f"weights do not fit model.json: {e}", path=str(model_dir)) from None
    return model, meta


@functools.lru_cache(maxsize=8)
def _cached(model_dir: str) -> MLPUrgency:
    return load_urgency_model(Path(model_dir))[0]


def default_model_dir() -> Path:
    """The shipped MLP_urg: `models/urgency`."""
    return models_dir() / KIND


def default_urgency(model_dir: Path | None = None) -> MLPUrgency:
    """The urgency model of `model_dir` (default: `default_model_dir()`), read once per process."""
    return _cached(str(Path(model_dir or default_model_dir()).resolve()))
