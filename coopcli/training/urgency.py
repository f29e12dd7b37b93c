"""Fit of MLP_urg (HEUR's urgency) on the pairwise target of `coop generate-urgency-data`
(`coopcli.experiments.urgency_data`), through the one supervised loop (`training.supervised.fit`).

The paper's 2 x 16 tanh network u(x) (float64), trained on the pairwise target: loss =
mean((u(x_i) - u(x_j) - label)^2) over the rows where at least one order is feasible (`rows="any"`,
default) or both (`rows="both"`). Where only one order is feasible (a collision or an unfulfilled
pair in the other: about half the draws, mostly a far vehicle put first), its time loss is no cost
of that order, so the label is moved to favour the feasible order by at least
`infeasible_margin` = 1 s. Inputs normalized with the training mean/std, the target divided by its
std while training (multiplied back into the last layer, so u is in seconds). Validation split by
run (runs are correlated); `held_out` data (other runs, e.g. another seed's) is only measured.
Every metric set (`pair_metrics`) carries FIFO's ordering of the same rows beside the model's
(`arrival_order_accuracy`): the learned urgency is of use to HEUR only where it beats that.
torch is imported inside `train_urgency`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from coopcli.models.mlp import MLP
from coopcli.planning.planners import U_V_FLOOR
from coopcli.planning.urgency import FEATURE_NAMES
from coopcli.training.supervised import LoopConfig, fit, mlp_module, to_numpy
from coopcli.training.train_mlp import TrainingError


@dataclass(frozen=True)
class UrgencyTrainConfig:
    epochs: int = 200
    lr: float = 3e-3
    batch_size: int = 256
    val_fraction: float = 0.2
    seed: int = 0
    rows: str = "any"  # "any": rows with at least one feasible order; "both": both feasible
    infeasible_margin: float = 1.0  # [s] a row with one feasible order favours it by at least this

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or not (0 < self.val_fraction < 1) or not self.lr > 0:
            raise ValueError("epochs, batch_size >= 1, 0 < val_fraction < 1, lr > 0")
        if self.rows not in ("any", "both") or self.infeasible_margin < 0:
            raise ValueError('rows must be "any" or "both", infeasible_margin >= 0')


def training_targets(df: pd.DataFrame, cfg: UrgencyTrainConfig) -> tuple[pd.DataFrame, np.ndarray]:
    """The rows used and their targets u_i - u_j [s] (see the module docstring)."""
    fi, fj = df["feasible_ij"].to_numpy(bool), df["feasible_ji"].to_numpy(bool)
    keep = (fi & fj) if cfg.rows == "both" else (fi | fj)
    y = df["label"].to_numpy(float).copy()
    m = cfg.infeasible_margin
    y = np.where(fi & ~fj, np.maximum(y, m), np.where(fj & ~fi, np.minimum(y, -m), y))
    return df[keep], y[keep]


ORDER_CLEAR = 0.1  # [s] rows with |target| at most this have no clear better order: left out of order accuracy
METRICS_NOTE = ("baseline_mse: predicting u_i - u_j = 0; order_accuracy: sign of u_i - u_j vs the target "
                f"(rows with |target| > {ORDER_CLEAR} s); arrival_order_accuracy: the same rows ordered by FIFO's rule "
                "(smaller d_stop / max(v, 0.1 m/s) first, ties: i; d_stop as the feature, capped at 150 m)")


def pair_features(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """x_i, x_j (R, 4) float: the FEATURE_NAMES columns of i and of j."""
    return (df[[f"{f}_i" for f in FEATURE_NAMES]].to_numpy(float),
            df[[f"{f}_j" for f in FEATURE_NAMES]].to_numpy(float))


def pair_metrics(net: MLP, xi: np.ndarray, xj: np.ndarray, y: np.ndarray) -> dict:
    """rows, mse [s^2] of u_i - u_j against the target y (R,) [s], baseline_mse (u_i - u_j = 0),
    order_accuracy and arrival_order_accuracy on the rows with |y| > ORDER_CLEAR (None: no such row);
    {} for no rows. i is the lower slot index of each pair (the data draws i < j), so FIFO's tie goes to i."""
    if len(y) == 0:
        return {}
    d = net(xi)[:, 0].astype(float) - net(xj)[:, 0].astype(float)
    # i_first: FIFO's rule, i arrives at its stop line no later than j
    i_first = xi[:, 0] / np.maximum(xi[:, 1], U_V_FLOOR) <= xj[:, 0] / np.maximum(xj[:, 1], U_V_FLOOR)
    clear = np.abs(y) > ORDER_CLEAR
    truth = y[clear] > 0

    def share(pred: np.ndarray) -> float | None:
        return float(np.mean(pred == truth)) if clear.any() else None

    return {"rows": int(len(y)), "mse": float(np.mean((d - y) ** 2)), "baseline_mse": float(np.mean(y ** 2)),
            "order_accuracy": share(d[clear] > 0), "arrival_order_accuracy": share(i_first[clear]),
            "order_rows": int(clear.sum())}


def held_out_metrics(net: MLP, df: pd.DataFrame, cfg: UrgencyTrainConfig = UrgencyTrainConfig()) -> dict:
    """`pair_metrics` of net on urgency data it was not trained on, the rows and targets chosen as
    for training (`training_targets`), plus the runs, the data's fingerprint and the same metrics on
    the rows where both orders are feasible (`both_feasible`: there the target is the time-loss
    difference itself, not moved toward the one feasible order)."""
    use, y = training_targets(df, cfg)
    xi, xj = pair_features(use)
    both = (use["feasible_ij"] & use["feasible_ji"]).to_numpy(bool)
    return {**pair_metrics(net, xi, xj, y), "runs": int(use["run"].nunique()), "data_sha256": data_fingerprint(df),
            "both_feasible": pair_metrics(net, xi[both], xj[both], y[both])}


def data_fingerprint(df: pd.DataFrame) -> str:
    return hashlib.sha256(pd.util.hash_pandas_object(df, index=False).values.tobytes()).hexdigest()


def train_urgency(df: pd.DataFrame, cfg: UrgencyTrainConfig = UrgencyTrainConfig(),
                  on_epoch: Callable[[int, int, float], None] | None = None,
                  held_out: pd.DataFrame | None = None) -> tuple[MLP, dict]:
    """Fit MLP_urg on the pairwise target; returns the numpy MLP (u in seconds) and metadata
    (with `held_out_metrics` of `held_out`, data of other runs, when given)."""
    import torch  # noqa: PLC0415 (training only)

    use, y = training_targets(df, cfg)
    runs = np.unique(use["run"].to_numpy())
    if len(use) < 10 or len(runs) < 2:
        raise TrainingError(f"{len(use)} usable rows from {len(runs)} runs: need >= 10 rows from >= 2 runs")
    rng = np.random.default_rng(cfg.seed)
    n_val = max(1, int(round(cfg.val_fraction * len(runs))))
    val_runs = set(rng.choice(runs, n_val, replace=False).tolist())
    is_val = use["run"].isin(val_runs).to_numpy()
    xi, xj = pair_features(use)
    tr = ~is_val
    both = np.concatenate([xi[tr], xj[tr]])
    mean, std = both.mean(axis=0), np.maximum(both.std(axis=0), 1e-6)
    scale = max(float(np.std(y[tr])), 1e-6)

    net = mlp_module(len(FEATURE_NAMES), cfg.seed, double=True)

    def tens(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a))

    ti, tj = tens((xi[tr] - mean) / std), tens((xj[tr] - mean) / std)
    ty = tens(y[tr] / scale)

    def batch_loss(net, b):
        return torch.mean((net(ti[b])[:, 0] - net(tj[b])[:, 0] - ty[b]) ** 2)

    fitted = fit(net, len(ty), batch_loss, LoopConfig(epochs=cfg.epochs, lr=cfg.lr, batch_size=cfg.batch_size,
                                                      seed=cfg.seed), on_epoch=on_epoch)
    raw = to_numpy(fitted.net, mean, std)
    ws = list(raw.weights)
    bs = list(raw.biases)
    ws[-1] = ws[-1] * scale
    bs[-1] = np.zeros_like(bs[-1])  # the output bias cancels in u_i - u_j
    mlp = MLP(tuple(ws), tuple(bs), mean, std)

    meta = {
        "training": {"rows_total": int(len(df)), "rows_used": int(len(use)), "runs": int(len(runs)),
                     "val_runs": sorted(int(r) for r in val_runs), "target_scale": scale,
                     "rows": cfg.rows, "infeasible_margin": cfg.infeasible_margin, "epochs": cfg.epochs, "lr": cfg.lr,
                     "batch_size": cfg.batch_size, "seed": cfg.seed,
                     "final_train_loss": fitted.last_loss, "torch": fitted.torch_version,
                     "data_sha256": data_fingerprint(df)},
        "validation": pair_metrics(mlp, xi[is_val], xj[is_val], y[is_val]),
        "train_metrics": pair_metrics(mlp, xi[tr], xj[tr], y[tr]),
        "note": METRICS_NOTE,
    }
    if held_out is not None:
        meta["held_out"] = held_out_metrics(mlp, held_out, cfg)
    return mlp, meta
