"""MLP_acc trained against its multi-step error (`coop train acc --method rollout`).

Behaviour cloning (`train_mlp.train_acc`) fits one step on observed states; over 10 s its errors
compound, because the network then sees states it never saw in the data. Here the network is
first pre-trained by behaviour cloning, then trained on a loss over its own rollouts:

* Episodes: windows of `horizon` = 10 s of the recordings (a start every `stride` = 5 s, frames
  every `dt` = 0.2 s, the rollout's step); the egos of a window are its vehicles observed in every
  frame of it. Each ego is rolled out alone along its recorded route from its observed (s, v);
  every other vehicle (the recorded leader among them) replays its recording; the gap decisions
  are the observed ones, as in the labels.
* Features: each step, the library's feature extraction on the rolled-out state
  (`labels.samples.observed_features`, the functions of `coopcli.scene.features` that
  label extraction and the predictor use; one batch element per ego), so the network sees
  exactly the inputs it sees in prediction. They are numpy; the gradient of the loss with
  respect to the ego's position and speed passes through them by their forward-difference
  Jacobian (steps `EPS_S`, `EPS_V`; entries above `JAC_MAX` in magnitude are a discontinuity
  crossed, e.g. a leader switch, and are set to 0), and through the integrator, the predictor's
  ballistic step v' = max(v + a dt, 0), s' = s + (v + v')/2 tau (`prediction.rollout`).
* Loss: mean squared position error along the route [m^2] over all steps of all egos. The
  loop is the one supervised loop (`training.supervised.fit`), a batch = `batch_windows` windows.
* Validation by recording (20 %, as `train_acc`): the epoch of the lowest validation rollout
  loss is kept; the behaviour-cloning start competes as epoch 0 (kept when no epoch beats it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.labels.events import conflict_events
from coopcli.labels.samples import entry_times, observed_features, window_interactions
from coopcli.labels.tracks import prepare_tracks
from coopcli.map.scenario import ScenarioMap
from coopcli.models.mlp import MLPAcc
from coopcli.scene.index import SceneIndex, build_scene_index
from coopcli.training.supervised import LoopConfig, fit, mlp_module, progress, to_numpy
from coopcli.training.train_mlp import TrainConfig, Trained, TrainingError, split_by_recording, train_acc

EPS_S = 0.05  # [m] forward-difference step of the Jacobian in position
EPS_V = 0.05  # [m/s] ... in speed
JAC_MAX = 2.0  # [1/m, s/m per feature unit] larger entries are discontinuities, not slopes


@dataclass(frozen=True)
class RolloutConfig:
    """horizon, dt, stride [s] of the episodes; epochs, lr, batch_windows of the rollout phase;
    bc: the behaviour-cloning pre-training; val_fraction of the recordings; seed."""

    horizon: float = 10.0
    dt: float = 0.2
    stride: float = 5.0
    epochs: int = 15
    lr: float = 3e-3
    batch_windows: int = 8
    val_fraction: float = 0.2
    seed: int = 0
    bc: TrainConfig = TrainConfig()

    def __post_init__(self) -> None:
        if not (self.horizon > 0 and 0 < self.dt <= self.horizon and self.stride > 0):
            raise ValueError("horizon > 0, 0 < dt <= horizon, stride > 0")
        if self.epochs < 1 or self.batch_windows < 1 or not self.lr > 0 or not (0 < self.val_fraction < 1):
            raise ValueError("epochs, batch_windows >= 1, lr > 0, 0 < val_fraction < 1")


@dataclass(frozen=True)
class Window:
    """One episode: N vehicles of a window, K + 1 frames. s, v (N, K+1) [m, m/s] observed (NaN where
    absent), present (N, K+1), te (N, Z) entry times [s], ego (E,) the vehicles rolled out."""

    key: str
    idx: SceneIndex
    inter: object
    length: np.ndarray
    te: np.ndarray
    s: np.ndarray
    v: np.ndarray
    present: np.ndarray
    ego: np.ndarray
    dt: float


def episodes(tracks: pd.DataFrame, scenario: ScenarioMap, cfg: RolloutConfig = RolloutConfig(), tag: str = "0") -> list[Window]:
    """The rollout windows of associated tracks (module docstring); keys "<tag>:<recording>"."""
    tr = prepare_tracks(tracks, scenario)
    if tr.empty:
        raise TrainingError("no track is associated with a route of the map")
    events = conflict_events(tr, scenario)
    idx = build_scene_index(scenario)
    n_k = int(round(cfg.horizon / cfg.dt))
    stride = max(int(round(cfg.stride / cfg.dt)), 1)
    out = []
    for rec, g in tr.groupby("recording_id", sort=True):
        t_all = np.unique(g["t"].to_numpy())
        step = max(int(round(cfg.dt / max(float(np.median(np.diff(t_all))) if len(t_all) > 1 else cfg.dt, 1e-6))), 1)
        t_s = t_all[::step]
        sub = g[g["t"].isin(t_s)]
        tracks_r = np.array(sorted(sub["track_id"].unique()))
        meta = sub.groupby("track_id").agg(route=("route", "first"), length=("length", "median"),
                                           width=("width", "median")).loc[tracks_r]
        ti = pd.Index(tracks_r).get_indexer(sub["track_id"])
        fi = np.searchsorted(t_s, sub["t"].to_numpy())
        s_all = np.full((len(tracks_r), len(t_s)), np.nan)
        v_all = np.zeros_like(s_all)
        s_all[ti, fi], v_all[ti, fi] = sub["s_f"].to_numpy(), sub["v_f"].to_numpy()
        te_all = entry_times(events, str(rec), tracks_r, idx.zone_ids)
        for f0 in range(0, len(t_s) - n_k, stride):
            cols = slice(f0, f0 + n_k + 1)
            pres = np.isfinite(s_all[:, cols])
            veh = np.nonzero(pres.any(axis=1))[0]
            ego = np.nonzero(pres[veh].all(axis=1))[0]
            if not len(ego):
                continue
            route = meta["route"].to_numpy().astype(np.intp)[veh]
            length = meta["length"].to_numpy(float)[veh]
            s_w = s_all[veh, cols]
            inter = window_interactions(idx, route, length, meta["width"].to_numpy(float)[veh], s_w)
            te = te_all[veh] - t_s[f0]  # relative times keep the order; only their comparison matters
            out.append(Window(f"{tag}:{rec}", idx, inter, length, te, s_w, v_all[veh, cols], pres[veh], ego, cfg.dt))
    return out


def ego_features(w: Window, k: int, s_e: np.ndarray, v_e: np.ndarray, jacobian: bool = True):
    """MLP_acc inputs (E, 9) of the egos at frame k in the rolled-out states s_e, v_e (E,), every
    other vehicle as recorded; with `jacobian` also d(inputs)/ds and d(inputs)/dv (E, 9)."""
    e = len(w.ego)
    reps = 3 if jacobian else 1
    cols = np.arange(e * reps)
    ego = np.tile(w.ego, reps)
    s = np.repeat(w.s[:, k:k + 1], e * reps, axis=1)
    v = np.repeat(w.v[:, k:k + 1], e * reps, axis=1)
    pres = np.repeat(w.present[:, k:k + 1], e * reps, axis=1)
    s_b, v_b = np.tile(s_e, reps), np.tile(v_e, reps)
    if jacobian:
        s_b[e:2 * e] += EPS_S
        v_b[2 * e:] += EPS_V
    s[ego, cols], v[ego, cols], pres[ego, cols] = s_b, v_b, True
    x = observed_features(w.idx, w.inter, w.length, w.te, s, v, pres).acc.matrix()[ego, cols].astype(float)
    if not jacobian:
        return x[:e], None, None
    js, jv = (x[e:2 * e] - x[:e]) / EPS_S, (x[2 * e:] - x[:e]) / EPS_V
    js[np.abs(js) > JAC_MAX] = 0.0
    jv[np.abs(jv) > JAC_MAX] = 0.0
    return x[:e], js, jv


def rollout_errors(net, w: Window, mean, std, scale: float, a_max: float, b_max: float, grad: bool = True):
    """Squared position errors (E, K) [m^2] of the egos rolled out by the torch module `net`."""
    import torch  # noqa: PLC0415 (training only)

    dtype = next(net.parameters()).dtype
    mean_t, std_t = torch.tensor(mean, dtype=dtype), torch.tensor(std, dtype=dtype)
    s = torch.tensor(w.s[w.ego, 0], dtype=dtype)
    v = torch.tensor(w.v[w.ego, 0], dtype=dtype)
    dt = w.dt
    errs = []
    for k in range(w.s.shape[1] - 1):
        x, js, jv = ego_features(w, k, s.detach().numpy().astype(float), v.detach().numpy().astype(float), grad)
        xt = torch.tensor(x, dtype=dtype)
        if grad:
            xt = (xt + torch.tensor(js, dtype=dtype) * (s - s.detach())[:, None]
                  + torch.tensor(jv, dtype=dtype) * (v - v.detach())[:, None])
        a = torch.clamp(net((xt - mean_t) / std_t)[:, 0] * scale, -b_max, a_max)
        v_new = v + a * dt
        # the predictor's ballistic step, exact when the vehicle halts within it
        tau = torch.where(v_new < 0, v / torch.clamp(-a, min=1e-6), torch.full_like(v, dt))
        v_new = torch.clamp(v_new, min=0.0)
        s = s + 0.5 * (v + v_new) * tau
        v = v_new
        errs.append((s - torch.tensor(w.s[w.ego, k + 1], dtype=dtype)) ** 2)
    return torch.stack(errs, dim=1)


def _mean_loss(net, windows: Sequence[Window], mean, std, scale, a_max, b_max, grad: bool):
    import torch  # noqa: PLC0415

    errs = [rollout_errors(net, w, mean, std, scale, a_max, b_max, grad) for w in windows]
    return torch.cat([e.reshape(-1) for e in errs]).mean()


def rmse_at_end(net, windows: Sequence[Window], mean, std, scale, a_max, b_max) -> float:
    """RMSE [m] at the end of the horizon over every ego of `windows`."""
    import torch  # noqa: PLC0415

    with torch.no_grad():
        last = torch.cat([rollout_errors(net, w, mean, std, scale, a_max, b_max, False)[:, -1] for w in windows])
    return float(torch.sqrt(last.mean()))


def _load_into(net, acc: MLPAcc) -> None:
    import torch  # noqa: PLC0415

    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for m, w, b in zip(lin, acc.net.weights, acc.net.biases):
            m.weight.copy_(torch.tensor(np.asarray(w).T, dtype=m.weight.dtype))
            m.bias.copy_(torch.tensor(np.asarray(b), dtype=m.bias.dtype))


def train_rollout(label_dirs: Sequence[Path], recordings: Sequence[tuple[pd.DataFrame, ScenarioMap]],
                  cfg: RolloutConfig = RolloutConfig(),
                  on_epoch: Callable[[int, int, float], None] | None = None, bc: Trained | None = None) -> Trained:
    """MLP_acc: behaviour cloning on the labels folders (or the given `bc` model of `train_acc`),
    then the rollout loss on `recordings` ((associated tracks, their map) pairs; the tracks the
    labels came from)."""
    if bc is None:
        bc = train_acc(label_dirs, replace(cfg.bc, refit=False), progress(on_epoch, 0, cfg.bc.epochs + cfg.epochs))
    windows = [w for k, (t, m) in enumerate(recordings) for w in episodes(t, m, cfg, str(k))]
    if not windows:
        raise TrainingError(f"no rollout window of {cfg.horizon:g} s with a vehicle seen throughout")
    keys = np.array([w.key for w in windows])
    val = split_by_recording(keys, cfg.val_fraction, np.random.default_rng(cfg.seed))
    tr_w = [w for w, q in zip(windows, val) if not q]
    va_w = [w for w, q in zip(windows, val) if q]
    acc = MLPAcc(bc.net, bc.out_scale)
    mean, std, scale = bc.net.in_mean, bc.net.in_std, bc.out_scale
    net = mlp_module(len(mean), cfg.seed, double=True)
    _load_into(net, acc)
    lim = (acc.a_max, acc.b_max)
    bc_val = rmse_at_end(net, va_w, mean, std, scale, *lim)
    bc_state = {k: v.detach().clone() for k, v in net.state_dict().items()}

    def batch_loss(net, rows):
        return _mean_loss(net, [tr_w[int(i)] for i in rows], mean, std, scale, *lim, True)

    def val_loss(net):
        return _mean_loss(net, va_w, mean, std, scale, *lim, False)

    with_bc = progress(on_epoch, cfg.bc.epochs, cfg.bc.epochs + cfg.epochs)
    import torch  # noqa: PLC0415

    with torch.no_grad():
        bc_loss = float(val_loss(net))
    fitted = fit(net, len(tr_w), batch_loss, LoopConfig(epochs=cfg.epochs, lr=cfg.lr, batch_size=cfg.batch_windows,
                                                       seed=cfg.seed, patience=cfg.epochs), val_loss, with_bc)
    with torch.no_grad():
        ro_loss = float(val_loss(net))
    kept = fitted.epoch_kept
    if bc_loss <= ro_loss:  # no rollout epoch beat the behaviour-cloning start
        net.load_state_dict(bc_state)
        kept = 0
    end_val = rmse_at_end(net, va_w, mean, std, scale, *lim)
    numpy_net = to_numpy(net, mean, std)
    meta = dict(bc.meta)
    meta.update({
        "method": "rollout",
        "rollout": {"horizon": cfg.horizon, "dt": cfg.dt, "stride": cfg.stride, "epochs": cfg.epochs, "lr": cfg.lr,
                    "batch_windows": cfg.batch_windows, "seed": cfg.seed,
                    "windows_train": len(tr_w), "windows_val": len(va_w), "egos_val": int(sum(len(w.ego) for w in va_w)),
                    "recordings_val": sorted({str(k) for k in keys[val]}), "epoch_kept": kept,
                    "val_rmse_end_bc": bc_val, "val_rmse_end": end_val,
                    "val_mse_bc": bc_loss, "val_mse": min(bc_loss, ro_loss)},
        "validation_bc": bc.meta["validation"],
    })
    return Trained("acc", numpy_net, scale, meta, net)
