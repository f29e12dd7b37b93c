"""Training the HDV route classifier (`models.route_choice`) on recordings whose routes are known,
through the one supervised loop (`training.supervised.fit`).

Samples (`route_samples`): every `every` = 1 s of each recording, every associated vehicle
present then whose entry has at least two routes: its `ROUTE_FEATURES` on every route of its
entry (the candidates), the label (its associated route: on recordings the whole track shows
it), the rule's route (`prediction.interactions.assumed_routes`, the predictor's conservative
choice) and whether it is still before the point where its route parts from another candidate
(`undecided`: the samples where the choice is not yet visible in the path).

Fit: scores of the shared 2 x 16 network, softmax over each sample's candidates, cross entropy
with the label; inputs normalized with the training candidates' mean / std; validation split by
recording (20 %); Adam, lr 3e-3, batches of 256 samples, 100 epochs. Metrics: accuracy of the
classifier and of the rule on the validation samples, all and undecided ones.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from coopcli.labels.events import route_divergence
from coopcli.labels.tracks import prepare_tracks
from coopcli.map.scenario import ScenarioMap
from coopcli.models.route_choice import ROUTE_FEATURES, RouteChoiceModel, RouteGeometry, pick_routes
from coopcli.scene.interactions import assumed_routes
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state
from coopcli.training.supervised import LoopConfig, fit, mlp_module, to_numpy
from coopcli.training.train_mlp import TrainingError, split_by_recording


@dataclass(frozen=True)
class RouteSamples:
    """M samples over R routes: x (M, R, F), cand (M, R) bool, y (M,) label route, rule (M,) the
    rule's route, undecided (M,) bool, key (M,) "<site>:<recording>"."""

    x: np.ndarray
    cand: np.ndarray
    y: np.ndarray
    rule: np.ndarray
    undecided: np.ndarray
    key: np.ndarray

    @staticmethod
    def concat(parts: Sequence["RouteSamples"]) -> "RouteSamples":
        n_r = max(p.cand.shape[1] for p in parts)

        def pad(a: np.ndarray, fill) -> np.ndarray:
            w = [(0, 0), (0, n_r - a.shape[1])] + [(0, 0)] * (a.ndim - 2)
            return np.pad(a, w, constant_values=fill)

        return RouteSamples(np.concatenate([pad(p.x, 0.0) for p in parts]), np.concatenate([pad(p.cand, False) for p in parts]),
                            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("y", "rule", "undecided", "key")))


@dataclass(frozen=True)
class RouteTrainConfig:
    every: float = 1.0  # [s] sample step
    epochs: int = 100
    lr: float = 3e-3
    batch_size: int = 256
    val_fraction: float = 0.2
    seed: int = 0


def route_samples(tracks: pd.DataFrame, scenario: ScenarioMap, every: float = 1.0, tag: str = "0") -> RouteSamples:
    """The classifier's samples of associated tracks on their map (module docstring)."""
    tr = prepare_tracks(tracks, scenario)
    if not {"x", "y"} <= set(tr.columns):
        raise TrainingError("tracks table lacks x, y (the observed positions)")
    idx = build_scene_index(scenario)
    div = route_divergence(scenario)
    geo = RouteGeometry(scenario, div)
    entries = np.array([r.entry_id for r in scenario.routes])
    same_entry = entries[:, None] == entries[None, :]
    n_r = len(scenario.routes)
    parts = []
    for rec, g in tr.groupby("recording_id", sort=True):
        t_all = np.unique(g["t"].to_numpy())
        tracks_r = np.array(sorted(g["track_id"].unique()))
        ti = pd.Index(tracks_r).get_indexer(g["track_id"])
        fi = np.searchsorted(t_all, g["t"].to_numpy())
        arr = {c: np.full((len(tracks_r), len(t_all)), np.nan) for c in ("x", "y", "v_f", "a_f", "s_f")}
        for c in arr:
            arr[c][ti, fi] = g[c].to_numpy(float)
        route = g.groupby("track_id")["route"].first().loc[tracks_r].to_numpy(np.intp)
        grid = np.arange(t_all[0], t_all[-1] + 1e-9, every)
        for f in np.unique(np.clip(np.searchsorted(t_all, grid - 1e-9), 0, len(t_all) - 1)):
            veh = np.nonzero(np.isfinite(arr["s_f"][:, f]))[0]
            veh = veh[same_entry[route[veh]].sum(axis=1) >= 2]
            if not len(veh):
                continue
            obs = geo.observe(t_all, arr["x"], arr["y"], arr["v_f"], arr["a_f"], arr["s_f"], route, veh, int(f))
            cand = same_entry[route[veh]]
            st = make_state(route[veh], obs.s, obs.v, n_r, is_cav=False, candidate_routes=cand)
            rule, _ = assumed_routes(idx, st)
            d = np.where(cand & (np.arange(n_r)[None, :] != route[veh][:, None]), div[route[veh]], np.inf)
            undecided = np.nan_to_num(d, nan=np.inf).min(axis=1) > obs.s
            parts.append(RouteSamples(geo.features(obs, cand), cand, route[veh], np.asarray(rule, np.intp), undecided,
                                      np.full(len(veh), f"{tag}:{rec}", dtype=object)))
    if not parts:
        return RouteSamples(np.zeros((0, n_r, len(ROUTE_FEATURES))), np.zeros((0, n_r), bool), *(np.zeros(0, t) for t in
                            (np.intp, np.intp, bool, object)))
    return RouteSamples.concat(parts)


def route_accuracy(model: RouteChoiceModel | None, smp: RouteSamples) -> dict:
    """Accuracy of the classifier (None: the rule alone) and of the rule on samples, all and undecided."""
    p = np.argmax(model.probabilities(smp.x, smp.cand), axis=1) if model is not None else smp.rule
    out = {"samples": int(len(smp.y)), "undecided_samples": int(smp.undecided.sum())}
    for name, pick in (("classifier", p), ("rule", smp.rule)):
        hit = pick == smp.y
        out[name] = float(hit.mean()) if len(hit) else None
        out[f"{name}_undecided"] = float(hit[smp.undecided].mean()) if smp.undecided.any() else None
    return out


def train_route_classifier(samples: RouteSamples, cfg: RouteTrainConfig = RouteTrainConfig(),
                           on_epoch: Callable[[int, int, float], None] | None = None) -> tuple[RouteChoiceModel, dict]:
    """The classifier and its metadata (validation metrics beside the rule)."""
    import torch  # noqa: PLC0415 (training only)

    if len(samples.y) < 10:
        raise TrainingError(f"{len(samples.y)} route samples: need at least 10 of vehicles with two or more routes")
    val = split_by_recording(samples.key, cfg.val_fraction, np.random.default_rng(cfg.seed))
    tr = ~val
    rows = samples.x[tr][samples.cand[tr]]
    mean, std = rows.mean(axis=0), np.where(rows.std(axis=0) > 1e-6, rows.std(axis=0), 1.0)
    x = torch.tensor((samples.x[tr] - mean) / std, dtype=torch.float32)
    cand = torch.tensor(samples.cand[tr])
    y = torch.tensor(samples.y[tr], dtype=torch.long)
    net = mlp_module(len(ROUTE_FEATURES), cfg.seed)
    ce = torch.nn.CrossEntropyLoss()

    def batch_loss(net, b):
        score = net(x[b])[..., 0].masked_fill(~cand[b], -1e9)
        return ce(score, y[b])

    fitted = fit(net, len(y), batch_loss, LoopConfig(epochs=cfg.epochs, lr=cfg.lr, batch_size=cfg.batch_size,
                                                     seed=cfg.seed), on_epoch=on_epoch)
    model = RouteChoiceModel(to_numpy(fitted.net, mean, std))

    def sub(m: np.ndarray) -> RouteSamples:
        return RouteSamples(samples.x[m], samples.cand[m], samples.y[m], samples.rule[m], samples.undecided[m], samples.key[m])

    meta = {"training": {"samples": int(tr.sum()), "epochs": cfg.epochs, "lr": cfg.lr, "batch_size": cfg.batch_size,
                         "seed": cfg.seed, "every": cfg.every, "final_loss": fitted.last_loss,
                         "torch_version": fitted.torch_version},
            "validation": {"recordings": sorted({str(k) for k in samples.key[val]}), **route_accuracy(model, sub(val))}}
    return model, meta


__all__ = ["RouteSamples", "RouteTrainConfig", "pick_routes", "route_accuracy", "route_samples", "train_route_classifier"]
