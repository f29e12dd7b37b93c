"""Numpy inference of the small MLPs (MLP_gap, MLP_acc): layers of tanh units, a linear output.

Weights come as arrays (trained with torch elsewhere, saved e.g. as safetensors); inputs are
normalized with the training mean/std. `MLP.random` gives random weights of the paper's size
(2 x 16 tanh) for benchmarks. torch is not imported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES, GAP_INPUT_SETS, AccFeatures, GapFeatures


@dataclass(frozen=True)
class MLP:
    """weights[k] (n_in_k, n_out_k), biases[k] (n_out_k,); tanh after every layer but the last.
    Inference runs in float32 with the normalization folded into the first layer and tanh by a
    Pade approximant (|error| < 1e-4, see `tanh`): the networks are tiny, the batches large.

    in_mean / in_std (n_in,): x is normalized as (x - in_mean) / in_std before the first layer.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    in_mean: np.ndarray
    in_std: np.ndarray

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.biases) or not self.weights:
            raise ValueError("MLP needs as many bias vectors as weight matrices, at least one")
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[1],):
                raise ValueError(f"layer {k}: weight {w.shape} and bias {b.shape} do not fit")
            if k and w.shape[0] != self.weights[k - 1].shape[1]:
                raise ValueError(f"layer {k}: input size {w.shape[0]} != previous output {self.weights[k - 1].shape[1]}")
        n_in = self.weights[0].shape[0]
        if self.in_mean.shape != (n_in,) or self.in_std.shape != (n_in,) or np.any(self.in_std <= 0):
            raise ValueError(f"in_mean/in_std must be ({n_in},), in_std > 0")
        # inference copies: float32, the input normalization folded into the first layer
        w0 = np.asarray(self.weights[0], dtype=float) / self.in_std[:, None]
        b0 = np.asarray(self.biases[0], dtype=float) - (self.in_mean / self.in_std) @ np.asarray(self.weights[0], dtype=float)
        ws = (w0, *self.weights[1:])
        bs = (b0, *self.biases[1:])
        object.__setattr__(self, "_w", tuple(np.asarray(w, dtype=np.float32) for w in ws))
        object.__setattr__(self, "_b", tuple(np.asarray(b, dtype=np.float32) for b in bs))

    @property
    def n_in(self) -> int:
        return self.weights[0].shape[0]

    @classmethod
    def random(cls, n_in: int, n_out: int, rng: np.random.Generator, hidden: tuple[int, ...] = (16, 16)) -> MLP:
        sizes = (n_in, *hidden, n_out)
        ws = tuple(rng.normal(0.0, 1.0 / np.sqrt(a), (a, b)) for a, b in zip(sizes[:-1], sizes[1:]))
        bs = tuple(np.zeros(b) for b in sizes[1:])
        return cls(ws, bs, np.zeros(n_in), np.ones(n_in))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(..., n_in) -> (..., n_out) float32."""
        lead = x.shape[:-1]
        h = np.asarray(x, dtype=np.float32).reshape(-1, x.shape[-1])
        last = len(self._w) - 1
        for k, (w, b) in enumerate(zip(self._w, self._b)):
            h = h @ w
            h += b
            if k < last:
                h = tanh(h)
        return h.reshape(*lead, -1)


_TANH_CLIP = np.float32(4.97)  # the approximant reaches 1 - 1e-4 here and is clipped beyond


def tanh(x: np.ndarray) -> np.ndarray:
    """tanh by its [7/6] Pade approximant (Lambert's continued fraction), |error| < 1e-4 on the
    real line; about 1.6 x faster than np.tanh in float32 on the MLP's 16-unit layers. In place."""
    np.minimum(x, _TANH_CLIP, out=x)
    np.maximum(x, -_TANH_CLIP, out=x)
    x2 = x * x
    den = x2 * np.float32(28.0)
    den += np.float32(3150.0)
    den *= x2
    den += np.float32(62370.0)
    den *= x2
    den += np.float32(135135.0)
    num = x2 + np.float32(378.0)
    num *= x2
    num += np.float32(17325.0)
    num *= x2
    num += np.float32(135135.0)
    num *= x
    num /= den
    return num


@dataclass(frozen=True)
class MLPAcc:
    """MLP_acc as an `AccelModel`: inputs ACC_FEATURE_NAMES, output acceleration [m/s^2] scaled by
    `out_scale`, clipped to [-b_max, a_max]."""

    net: MLP
    out_scale: float = 1.0
    a_max: float = 3.0  # [m/s^2]
    b_max: float = 9.0  # [m/s^2]

    def __post_init__(self) -> None:
        if self.net.n_in != len(ACC_FEATURE_NAMES):
            raise ValueError(f"MLP_acc takes {len(ACC_FEATURE_NAMES)} inputs, network has {self.net.n_in}")

    def accel(self, f: AccFeatures) -> np.ndarray:
        a = self.net(f.matrix())[..., 0]
        if self.out_scale != 1.0:
            a = a * self.out_scale
        return np.maximum(np.minimum(a, self.a_max), -self.b_max)


@dataclass(frozen=True)
class MLPGap:
    """MLP_gap as a `GapModel`: inputs `features` (one of GAP_INPUT_SETS; default the paper's
    GAP_FEATURE_NAMES), output a logit; accept where logit > 0."""

    net: MLP
    features: tuple[str, ...] = GAP_FEATURE_NAMES

    def __post_init__(self) -> None:
        if tuple(self.features) not in GAP_INPUT_SETS.values():
            raise ValueError(f"unknown MLP_gap inputs {list(self.features)}")
        if self.net.n_in != len(self.features):
            raise ValueError(f"MLP_gap with inputs {list(self.features)} takes {len(self.features)} inputs, "
                             f"network has {self.net.n_in}")

    @property
    def inputs(self) -> frozenset[str]:
        return frozenset((*self.features, "valid"))

    def accept_gap(self, g: GapFeatures) -> np.ndarray:
        ask = np.broadcast_to(g.valid, g.d_stop_j.shape)
        out = np.zeros(ask.shape, dtype=bool)
        if ask.any():
            out[ask] = self.net(g.matrix(ask, self.features))[:, 0] > 0.0
        return out & (g.d_stop_j > 0.0)
