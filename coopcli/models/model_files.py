"""Trained MLP files: `model.safetensors` (weights, no pickle) + `model.json` (metadata).

A model folder holds one network (MLP_gap or MLP_acc). The weights are numpy-convention arrays
`w0, b0, w1, b1, ...` (w_k of shape (n_in, n_out)); model.json gives the kind, the feature list
(MLP_gap: one of the protocol's GAP_INPUT_SETS; MLP_acc: ACC_FEATURE_NAMES), the input normalization
(mean/std), the output scale of MLP_acc, the training-data fingerprint, validation metrics,
seed and torch version. Loading needs neither torch nor pickle: `load_model(dir)` returns the
numpy `MLPGap` / `MLPAcc` of `coopcli.models.mlp`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopcli.errors import CoopError
from coopcli.fileio import atomic_write, atomic_write_text
from coopcli.models.mlp import MLP, MLPAcc, MLPGap
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_INPUT_SETS

MODEL_JSON = "model.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT = "coop-mlp"
FORMAT_VERSION = 1
FEATURES = {"gap": tuple(GAP_INPUT_SETS.values()), "acc": (ACC_FEATURE_NAMES,)}  # accepted feature lists


class ModelFileError(CoopError):
    """A model folder that is missing, incomplete or inconsistent."""


@dataclass(frozen=True)
class LoadedModel:
    """kind "gap" | "acc"; model: MLPGap | MLPAcc; net: its MLP; meta: model.json as a dict."""

    kind: str
    model: MLPGap | MLPAcc
    net: MLP
    meta: dict


def write_mlp_files(out_dir: Path, net: MLP, doc: dict) -> None:
    """Write an MLP's weights (`w0, b0, w1, ...`, float64) and model.json (each atomically).
    doc: kind, features and kind-specific fields; format, layers and normalization are added."""
    from safetensors.numpy import save_file

    tensors = {}
    for k, (w, b) in enumerate(zip(net.weights, net.biases)):
        tensors[f"w{k}"] = np.ascontiguousarray(w, dtype=np.float64)
        tensors[f"b{k}"] = np.ascontiguousarray(b, dtype=np.float64)
    full = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "layers": [[int(w.shape[0]), int(w.shape[1])] for w in net.weights],
        "activation": "tanh",
        "normalization": {"mean": [float(x) for x in net.in_mean], "std": [float(x) for x in net.in_std]},
        **doc,
    }
    out_dir = Path(out_dir)
    atomic_write(out_dir / WEIGHTS_FILE, lambda tmp: save_file(tensors, str(tmp)))
    atomic_write_text(out_dir / MODEL_JSON, json.dumps(full, indent=2, sort_keys=True) + "\n")


def read_mlp_files(model_dir: Path, features: dict[str, tuple[tuple[str, ...], ...]], made_by: str) -> tuple[MLP, dict]:
    """Read a model folder written by `write_mlp_files` (no pickle, no torch): (MLP, model.json).

    features: accepted kinds and the feature lists each may have; made_by: the command that
    writes such folders (for the error message). Raises ModelFileError on bad content."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    model_dir = Path(model_dir)
    jp, wp = model_dir / MODEL_JSON, model_dir / WEIGHTS_FILE
    for p in (jp, wp):
        if not p.is_file():
            raise ModelFileError(f"no {p.name} (expected the output of `{made_by}`)", path=str(model_dir))
    try:
        meta = json.loads(jp.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ModelFileError(f"not JSON: {e}", path=str(jp)) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFileError(f"not a {FORMAT} model description", path=str(jp))
    if meta.get("version") != FORMAT_VERSION:
        raise ModelFileError(f"model format version {meta.get('version')} (this coop reads {FORMAT_VERSION})", path=str(jp))
    kind = meta.get("kind")
    if kind not in features:
        raise ModelFileError(f"kind must be {' or '.join(features)}, got {kind!r}", path=str(jp))
    if tuple(meta.get("features", ())) not in features[kind]:
        known = " or ".join(str(list(f)) for f in features[kind])
        raise ModelFileError(f"feature list {meta.get('features')} is not one this coop reads ({known})", path=str(jp))
    try:
        t = load_file(str(wp))
    except (SafetensorError, OSError, ValueError) as e:
        raise ModelFileError(f"cannot read safetensors: {e}", path=str(wp)) from None
    n_layers = sum(1 for k in t if k.startswith("w"))
    try:
        norm = meta["normalization"]
        net = MLP(tuple(t[f"w{k}"] for k in range(n_layers)), tuple(t[f"b{k}"] for k in range(n_layers)),
                  np.asarray(norm["mean"], dtype=float), np.asarray(norm["std"], dtype=float))
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(f"weights do not fit model.json: {e}", path=str(model_dir)) from None
    return net, meta


def save_model(out_dir: Path, kind: str, net: MLP, meta: dict, out_scale: float = 1.0,
               features: tuple[str, ...] | None = None) -> None:
    """Write an MLP_gap / MLP_acc folder. meta: extra metadata (metrics, fingerprint, ...);
    features: the network's inputs (default: the kind's first list, the paper's)."""
    if kind not in FEATURES:
        raise ValueError(f"kind must be gap or acc, got {kind!r}")
    features = FEATURES[kind][0] if features is None else tuple(features)
    if features not in FEATURES[kind]:
        raise ValueError(f"{kind} inputs {list(features)} are not one of {[list(f) for f in FEATURES[kind]]}")
    write_mlp_files(out_dir, net, {
        "kind": kind,
        "features": list(features),
        "output": "logit (accept where > 0, sigmoid for the probability)" if kind == "gap" else "acceleration / out_scale",
        "out_scale": float(out_scale),
        **meta,
    })


def load_model(model_dir: Path) -> LoadedModel:
    """Read an MLP_gap / MLP_acc folder (no pickle, no torch). Raises ModelFileError on bad content."""
    net, meta = read_mlp_files(model_dir, FEATURES, "coop train")
    try:
        if meta["kind"] == "gap":
            model: MLPGap | MLPAcc = MLPGap(net, tuple(meta["features"]))
        else:
            model = MLPAcc(net, out_scale=float(meta.get("out_scale", 1.0)))
    except (TypeError, ValueError) as e:
        raise ModelFileError(f"weights do not fit model.json: {e}", path=str(model_dir)) from None
    return LoadedModel(meta["kind"], model, net, meta)


def reference_forward(net: MLP, x: np.ndarray) -> np.ndarray:
    """Exact float64 forward pass (np.tanh, no folding) of an MLP: (..., n_in) -> (..., n_out).
    The reference the fast float32 `MLP.__call__` is checked against (and torch against it)."""
    h = (np.asarray(x, dtype=float) - net.in_mean) / net.in_std
    last = len(net.weights) - 1
    for k, (w, b) in enumerate(zip(net.weights, net.biases)):
        h = h @ np.asarray(w, dtype=float) + np.asarray(b, dtype=float)
        if k < last:
            h = np.tanh(h)
    return h
