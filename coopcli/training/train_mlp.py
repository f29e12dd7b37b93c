"""Training MLP_gap (supervised, BCE) and MLP_acc (behaviour cloning, MSE) with torch, through the
one supervised loop of `coopcli.training.supervised`.

torch is imported only inside the training functions: no other command pays for it.

* Networks: the paper's 2 hidden layers of 16 tanh units; MLP_gap has one logit output (sigmoid +
  binary cross entropy, `BCEWithLogitsLoss`), MLP_acc one linear output (acceleration / out_scale,
  out_scale = std of the training accelerations).
* Inputs normalized with the training split's mean and std (stored in model.json).
* Held-out validation split BY RECORDING (a recording's samples are strongly correlated, so a
  row split would leak): `val_fraction` = 20 % of the recordings (at least one), chosen with the seed.
* MLP_gap: intersection and roundabout samples of the training split are resampled to equal
  counts (the smaller group drawn with replacement), as in DESIGN.md; validation is not resampled.
* MLP_gap is regularized for the few independent decisions a recording holds (a gap sample is a
  frame every 0.2 s, so one vehicle waiting 30 s at a line gives 150 nearly equal samples): weight
  decay 0.1 (AdamW, `DEFAULT_WEIGHT_DECAY`); MLP_acc keeps 0 (plain Adam). Measured with 3-fold
  cross-validation by recording on 36 synthetic recordings of 2 min each (docs/evaluation.md),
  held-out accuracy, training seeds 1 and 2: main-road 0.695 / 0.707 -> 0.737 / 0.731, t-junction
  0.882 / 0.878 -> 0.885 / 0.883 (critical-gap rule 0.688 and 0.870). On MLP_acc it raised the
  validation RMSE (0.555 -> 0.565 m/s^2). On the 7 shipped maps at once (10 times the samples of
  one site) it lowered the held-out accuracy of the pooled MLP_gap on 3 maps and raised it on 4
  (mean 0.802 -> 0.793): train on many sites with `weight_decay=0` (`--weight-decay 0`), as the
  shipped models/gap is. Optional `per_decision` (off): each decision (recording,
  i, j, zone) weighs 1 in the loss, shared by its frames; with weight decay it added little
  (main-road 0.745 / 0.737, t-junction 0.884 / 0.883), and alone on a small set of decisions it
  lost to per-frame weights (validation accuracy 0.875 vs 0.978), because the accuracy is counted
  per frame.
* MLP_gap inputs (`gap_inputs`, `coop train gap --inputs`): by default the paper's four
  (d_targ_i, v_i, d_stop_j, v_j) and the follow-up flag (i's leader is inside the zone: the
  follow-up headway of gap-acceptance theory, HCM 2010, which the critical-gap rule uses as well);
  "paper" gives the four alone. Without the flag no learner beat the rule on the synthetic
  t-junction recordings, with it both MLP_gap and boosted trees did (docs/evaluation.md).
* Refit (`refit`, default on for MLP_gap, off for MLP_acc): after the validated run, the saved
  weights are trained again, same configuration and as many epochs as the validated run kept, on
  every recording (the validation ones too); model.json keeps the validated run's metrics. A
  site's gap samples are few independent decisions (above), so leaving 20 % of its recordings
  out of the saved model costs accuracy; MLP_acc has samples enough.
* Adam / AdamW (lr 3e-3), mini-batches of 256, `epochs` = 150; torch and numpy seeded; one thread so that
  a run is reproducible. Optional early stopping (`patience`, off by default): keep the weights of
  the epoch with the lowest validation loss and stop `patience` epochs after it (`epoch_kept` in the
  metrics). Measured on synthetic recordings (docs/evaluation.md) it did not help on average, and
  with a validation split of a few recordings it can keep an untrained network (epoch 1 on
  main-road, seed 3: held-out gap accuracy 0.70 instead of 0.81 after 150 epochs).
* Metrics on the validation split, next to a constant baseline: for MLP_gap BCE and accuracy vs
  the training base rate; for MLP_acc MSE and RMSE vs the training mean acceleration.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.errors import CoopError
from coopcli.training.supervised import HIDDEN, Fitted, LoopConfig, fit, mlp_module, progress, to_numpy
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES, GAP_INPUT_SETS

DEFAULT_WEIGHT_DECAY = {"gap": 0.1, "acc": 0.0}  # module docstring: measured on synthetic recordings
DEFAULT_REFIT = {"gap": True, "acc": False}  # module docstring
DEFAULT_GAP_INPUTS = "follow-up"  # key of GAP_INPUT_SETS (module docstring)
ROUNDABOUT = "roundabout"


class TrainingError(CoopError):
    """Training data that cannot give a model (too few recordings, no samples, one class only)."""


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 150
    lr: float = 3e-3
    batch_size: int = 256
    val_fraction: float = 0.2
    seed: int = 0
    patience: int | None = None  # [epochs] early stopping: stop this long after the best validation loss (None: off)
    weight_decay: float | None = None  # [-] decoupled L2 (AdamW; 0: plain Adam); None: DEFAULT_WEIGHT_DECAY of the model
    per_decision: bool = False  # MLP_gap: each (recording, i, j, zone) decision weighs 1 in total, not 1 per frame
    gap_inputs: str = DEFAULT_GAP_INPUTS  # MLP_gap input set, a key of GAP_INPUT_SETS ("paper": the paper's four)
    refit: bool | None = None  # train the saved model again on all recordings after validation; None: DEFAULT_REFIT

    def decay(self, kind: str) -> float:
        """The weight decay used for model `kind` ("gap" | "acc")."""
        return DEFAULT_WEIGHT_DECAY[kind] if self.weight_decay is None else self.weight_decay

    def refits(self, kind: str) -> bool:
        """Whether model `kind` is refitted on all recordings after validation."""
        return DEFAULT_REFIT[kind] if self.refit is None else self.refit

    def __post_init__(self) -> None:
        if self.patience is not None and self.patience < 1:
            raise ValueError("patience must be >= 1 epoch (or None: no early stopping)")
        if self.weight_decay is not None and self.weight_decay < 0:
            raise ValueError("weight_decay must be >= 0")
        if self.gap_inputs not in GAP_INPUT_SETS:
            raise ValueError(f"gap_inputs must be one of {', '.join(GAP_INPUT_SETS)}, got {self.gap_inputs!r}")
        if self.epochs < 1 or self.batch_size < 1 or not (0 < self.val_fraction < 1) or not self.lr > 0:
            raise ValueError("epochs, batch_size >= 1, 0 < val_fraction < 1, lr > 0")


@dataclass(frozen=True)
class Trained:
    """kind "gap" | "acc"; net: numpy MLP of the trained weights; out_scale; meta for model.json;
    module: the torch module (for parity checks)."""

    kind: str
    net: MLP
    out_scale: float
    meta: dict
    module: object
    features: tuple[str, ...] | None = None  # the network's inputs (None: the kind's default list)


def fingerprint(files: Sequence[Path]) -> dict:
    """sha256 of every label file and one sha256 over them (order-independent)."""
    per = {}
    for f in files:
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        per[str(f)] = h.hexdigest()
    total = hashlib.sha256("".join(sorted(per.values())).encode()).hexdigest()
    return {"sha256": total, "files": per}


def load_tables(label_dirs: Sequence[Path], table: str, columns: Sequence[str] = ()) -> tuple[pd.DataFrame, dict]:
    """Concatenate `table`.parquet of several labels folders (written by `coop extract-labels`);
    `rec_key` = folder index + recording id. columns: needed besides the table's model inputs."""
    frames, files = [], []
    for k, d in enumerate(label_dirs):
        path = Path(d) / f"{table}.parquet"
        if not path.is_file():
            raise TrainingError(f"no {path.name} here (expected the output of `coop extract-labels`)", path=str(d))
        try:
            df = pd.read_parquet(path)
        except Exception as e:  # pyarrow raises several types for a bad file
            raise TrainingError(f"cannot read Parquet: {e}", path=str(path)) from None
        need = {"recording_id", "scene_kind", *columns,
                *(GAP_FEATURE_NAMES + ("i_first",) if table == "gap" else ACC_FEATURE_NAMES + ("a",))}
        if need - set(df.columns):
            raise TrainingError(f"lacks column(s) {', '.join(sorted(need - set(df.columns)))}", path=str(path))
        frames.append(df.assign(rec_key=f"{k}:" + df["recording_id"].astype(str)))
        files.append(path)
    return pd.concat(frames, ignore_index=True), fingerprint(files)


def _where(label_dirs: Sequence[Path]) -> tuple[str | None, str]:
    """(path for the error, text naming the folders in the message) of the labels folders."""
    if len(label_dirs) == 1:
        return str(label_dirs[0]), "the labels"
    return None, "the labels folders " + ", ".join(map(str, label_dirs))


def _check_samples(df: pd.DataFrame, label_dirs: Sequence[Path], what: str, table: str) -> None:
    """TrainingError naming the folders unless `df` holds samples of at least 2 recordings."""
    path, folders = _where(label_dirs)
    if df.empty:
        files = f"{table}.parquet has" if path else f"every {table}.parquet has"
        raise TrainingError(f"no {what} in {folders} ({files} no usable rows: these recordings hold none)", path=path)
    keys = sorted(set(df["rec_key"]))
    if len(keys) < 2:
        k, rec = keys[0].split(":", 1)
        raise TrainingError(
            f"the {what} all come from one recording ({rec} of {label_dirs[int(k)]}); a held-out split by recording "
            "needs at least 2 recordings: import more recordings of the site (`coop import-dataset FOLDER` reads every recording "
            "in it) or pass more labels folders (`coop train ... labels/a labels/b`)",
            path=path,
        )


def split_by_recording(keys: np.ndarray, val_fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Bool mask of the validation rows: whole recordings."""
    rec = np.array(sorted(set(keys)))
    if len(rec) < 2:
        raise TrainingError(f"need samples from at least 2 recordings for a held-out split, got {len(rec)}")
    n_val = min(max(int(round(val_fraction * len(rec))), 1), len(rec) - 1)
    val = set(rng.permutation(rec)[:n_val])
    return np.array([k in val for k in keys])


def _balance(kind: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """Row indices with intersection and roundabout samples at equal counts (upsampling the smaller)."""
    rb = np.nonzero(kind == ROUNDABOUT)[0]
    ix = np.nonzero(kind != ROUNDABOUT)[0]
    info = {"intersection": int(len(ix)), "roundabout": int(len(rb))}
    if not len(rb) or not len(ix):
        info["resampled"] = False
        return np.arange(len(kind)), info
    n = max(len(rb), len(ix))
    parts = [g if len(g) == n else np.r_[g, rng.choice(g, n - len(g), replace=True)] for g in (ix, rb)]
    info["resampled"] = True
    info["each_after"] = int(n)
    return np.concatenate(parts), info


DECISION_KEY = ("rec_key", "track_i", "track_j", "zone_id")


def decision_weights(df: pd.DataFrame, kind: np.ndarray) -> np.ndarray:
    """(n,) row weights of the (balanced) training rows: 1 / (rows of the row's decision (recording,
    i, j, zone)), so that a vehicle waiting long at a line does not outweigh many short decisions;
    then scaled so that the intersection and the roundabout rows weigh the same in total (as
    `_balance` makes their counts)."""
    missing = [c for c in DECISION_KEY if c not in df.columns]
    if missing:
        raise TrainingError(f"per-decision weights need the column(s) {', '.join(missing)} of `coop extract-labels`")
    w = 1.0 / df.groupby(list(DECISION_KEY), sort=False)["i_first"].transform("size").to_numpy(float)
    rb = kind == ROUNDABOUT
    if rb.any() and (~rb).any():
        w[rb] *= w[~rb].sum() / w[rb].sum()
    return w


def _norm(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    return mean, np.where(std > 1e-6, std, 1.0)


def fit_rows(x: np.ndarray, y: np.ndarray, loss_name: str, cfg: TrainConfig,
             on_epoch: Callable[[int, int, float], None] | None,
             x_val: np.ndarray | None = None, y_val: np.ndarray | None = None, w: np.ndarray | None = None,
             weight_decay: float = 0.0) -> Fitted:
    """A fresh 2 x 16 network fitted by the supervised loop (`training.supervised.fit`) to rows x
    (n, F) -> y (n,), loss "bce" (logits) or "mse", optional row weights w (n,). With
    `cfg.patience` and a validation split (x_val, y_val) early stopping keeps the best epoch."""
    import torch  # noqa: PLC0415 (training only)

    net = mlp_module(x.shape[1], cfg.seed)
    reduce = "none" if w is not None else "mean"
    loss_fn = torch.nn.BCEWithLogitsLoss(reduction=reduce) if loss_name == "bce" else torch.nn.MSELoss(reduction=reduce)
    wt = None if w is None else torch.tensor(w / w.mean(), dtype=torch.float32)[:, None]  # row weights of mean 1
    xt = torch.tensor(x, dtype=torch.float32)
    yt = torch.tensor(y, dtype=torch.float32)[:, None]

    def batch_loss(net, b):
        out = loss_fn(net(xt[b]), yt[b])
        return out if wt is None else (out * wt[b]).mean()

    val_loss = None
    if cfg.patience is not None and x_val is not None and y_val is not None and len(x_val) > 0:
        xv = torch.tensor(x_val, dtype=torch.float32)
        yv = torch.tensor(y_val, dtype=torch.float32)[:, None]
        plain = torch.nn.BCEWithLogitsLoss() if loss_name == "bce" else torch.nn.MSELoss()

        def val_loss(net):
            return plain(net(xv), yv)
    loop = LoopConfig(epochs=cfg.epochs, lr=cfg.lr, batch_size=cfg.batch_size, seed=cfg.seed,
                      weight_decay=weight_decay, patience=cfg.patience)
    return fit(net, len(xt), batch_loss, loop, val_loss, on_epoch)


def _bce(p: np.ndarray, y: np.ndarray) -> float:
    p = np.clip(p, 1e-7, 1 - 1e-7)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def train_gap(label_dirs: Sequence[Path], cfg: TrainConfig = TrainConfig(),
              on_epoch: Callable[[int, int, float], None] | None = None) -> Trained:
    """MLP_gap from the gap samples of labels folders."""
    from coopcli.models.model_files import reference_forward  # noqa: PLC0415

    features = GAP_INPUT_SETS[cfg.gap_inputs]
    df, fp = load_tables(label_dirs, "gap", features)
    _check_samples(df, label_dirs, "gap-acceptance samples", "gap")
    rng = np.random.default_rng(cfg.seed)
    val = split_by_recording(df["rec_key"].to_numpy(), cfg.val_fraction, rng)
    x = df[list(features)].to_numpy(float)
    y = df["i_first"].to_numpy(bool).astype(float)
    if len(np.unique(y[~val])) < 2:
        path, folders = _where(label_dirs)
        raise TrainingError(f"the training split of {folders} has one class only (every vehicle yielded, or none did): "
                            "train on more recordings, or another --seed for the split", path=path)
    refit = cfg.refits("gap")
    total = 2 * cfg.epochs if refit else cfg.epochs
    kind = df["scene_kind"].to_numpy()[~val]
    rows, bal = _balance(kind, rng)
    xtr, ytr = x[~val][rows], y[~val][rows]
    w = decision_weights(df[~val].iloc[rows], kind[rows]) if cfg.per_decision else None
    mean, std = _norm(xtr)
    fitted = fit_rows((xtr - mean) / std, ytr, "bce", cfg, progress(on_epoch, 0, total),
                               (x[val] - mean) / std, y[val], w, cfg.decay("gap"))
    net, best_ep = to_numpy(fitted.net, mean, std), fitted.epoch_kept
    p = 1.0 / (1.0 + np.exp(-reference_forward(net, x[val])[:, 0]))
    base = float(ytr.mean())
    yv = y[val]
    metrics = {
        "n_train": int(len(xtr)), "n_val": int(val.sum()),
        "recordings_val": sorted(set(df["rec_key"][val])),
        "val_bce": _bce(p, yv), "val_accuracy": float(np.mean((p > 0.5) == (yv > 0.5))),
        "baseline_bce": _bce(np.full(len(yv), base), yv),
        "baseline_accuracy": float(np.mean(yv == float(base > 0.5))),
        "train_base_rate": base, "epoch_kept": best_ep,
    }
    extra = {"balance": bal, "weight_decay": cfg.decay("gap"), "per_decision": cfg.per_decision,
             "inputs": cfg.gap_inputs, "refit": refit}
    if refit:
        # the saved weights: the same training on every recording (the validation ones too), for
        # as many epochs as the validated run kept; the metrics above are those of the validated run
        kind_all = df["scene_kind"].to_numpy()
        rows_all, extra["balance_refit"] = _balance(kind_all, rng)
        xa, ya = x[rows_all], y[rows_all]
        wa = decision_weights(df.iloc[rows_all], kind_all[rows_all]) if cfg.per_decision else None
        mean, std = _norm(xa)
        cfg_all = replace(cfg, epochs=best_ep, patience=None)
        fitted = fit_rows((xa - mean) / std, ya, "bce", cfg_all, progress(on_epoch, cfg.epochs, total),
                             None, None, wa, cfg.decay("gap"))
        net = to_numpy(fitted.net, mean, std)
        extra["n_refit"] = int(len(xa))
    meta = _meta(cfg, fp, metrics, fitted.torch_version, extra)
    return Trained("gap", net, 1.0, meta, fitted.net, features)


def train_acc(label_dirs: Sequence[Path], cfg: TrainConfig = TrainConfig(),
              on_epoch: Callable[[int, int, float], None] | None = None) -> Trained:
    """MLP_acc by behaviour cloning (MSE on the observed accelerations)."""
    from coopcli.models.model_files import reference_forward  # noqa: PLC0415

    df, fp = load_tables(label_dirs, "acc")
    df = df[np.isfinite(df["a"].to_numpy(float))]
    _check_samples(df, label_dirs, "acceleration samples", "acc")
    rng = np.random.default_rng(cfg.seed)
    val = split_by_recording(df["rec_key"].to_numpy(), cfg.val_fraction, rng)
    x = df[list(ACC_FEATURE_NAMES)].to_numpy(float)
    y = df["a"].to_numpy(float)
    mean, std = _norm(x[~val])
    scale = float(max(y[~val].std(), 1e-3))
    refit = cfg.refits("acc")
    total = 2 * cfg.epochs if refit else cfg.epochs
    fitted = fit_rows((x[~val] - mean) / std, y[~val] / scale, "mse", cfg, progress(on_epoch, 0, total),
                               (x[val] - mean) / std, y[val] / scale, None, cfg.decay("acc"))
    net, best_ep = to_numpy(fitted.net, mean, std), fitted.epoch_kept
    pred = reference_forward(net, x[val])[:, 0] * scale
    yv = y[val]
    base = float(y[~val].mean())
    mse = float(np.mean((pred - yv) ** 2))
    bmse = float(np.mean((base - yv) ** 2))
    metrics = {
        "n_train": int((~val).sum()), "n_val": int(val.sum()),
        "recordings_val": sorted(set(df["rec_key"][val])),
        "val_mse": mse, "val_rmse": float(np.sqrt(mse)), "baseline_mse": bmse, "baseline_rmse": float(np.sqrt(bmse)),
        "train_mean_a": base, "epoch_kept": best_ep,
    }
    extra = {"method": "bc", "weight_decay": cfg.decay("acc"), "refit": refit}
    if refit:  # as in train_gap: the saved weights see every recording; the metrics are the validated run's
        mean, std = _norm(x)
        scale = float(max(y.std(), 1e-3))
        fitted = fit_rows((x - mean) / std, y / scale, "mse", replace(cfg, epochs=best_ep, patience=None),
                             progress(on_epoch, cfg.epochs, total), None, None, None, cfg.decay("acc"))
        net = to_numpy(fitted.net, mean, std)
    meta = _meta(cfg, fp, metrics, fitted.torch_version, extra)
    return Trained("acc", net, scale, meta, fitted.net)


def _meta(cfg: TrainConfig, fp: dict, metrics: dict, torch_version: str, extra: dict) -> dict:
    return {
        "hidden": list(HIDDEN),
        "training_data": fp,
        "validation": metrics,
        "seed": cfg.seed,
        "torch_version": torch_version,
        "config": {"epochs": cfg.epochs, "patience": cfg.patience, "lr": cfg.lr, "batch_size": cfg.batch_size, "val_fraction": cfg.val_fraction},
        **extra,
    }


def save_trained(tr: Trained, out_dir: Path) -> None:
    from coopcli.models.model_files import save_model  # noqa: PLC0415

    save_model(out_dir, tr.kind, tr.net, tr.meta, tr.out_scale, tr.features)
