"""THE forward pass of the small MLPs (compiled): `MLP.__call__` and the compiled rollout kernel
(`prediction.rollout_numba`) both evaluate a network through `forward`, row by row.

Layers h <- tanh(h W_k + b_k), the last one linear; the weights as `MLP` holds them for inference
(float32, the input normalization folded into the first layer), packed into one block (`pack`).
Arithmetic in float32, each unit's sum in input order, tanh exact to 1 ulp (`tanh`).
"""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit

_F32 = np.float32


@njit(cache=True, error_model="numpy", inline="always")
def tanh(x):
    """tanh of a float32 in float64, rounded to float32: within 1 ulp of numpy's np.tanh (float32)
    everywhere (tests/models/test_models.py). Not np.tanh: numba maps it to glibc's tanhf, ~20-40 ns
    a call, which alone would cost ~40 ms per B = 100, N = 10 MLP rollout (and is itself up to 3 ulp
    off numpy's)."""
    y = np.float64(x)
    if abs(y) < 1e-4:  # (e - 1) / (e + 1) loses relative accuracy near 0; the series is exact here
        return _F32(y - y * y * y * (1.0 / 3.0))
    if y > 20.0:
        return _F32(1.0)
    if y < -20.0:
        return _F32(-1.0)
    e = np.exp(2.0 * y)
    return _F32((e - 1.0) / (e + 1.0))


def pack(ws: tuple[np.ndarray, ...], bs: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The layers as one block for `forward`: w (L, W, W) and b (L, W) float32, zero padded to the
    widest layer W, and width (L + 1,) int64, the layers' input and output sizes."""
    width = np.array([ws[0].shape[0], *(w.shape[1] for w in ws)], dtype=np.int64)
    n = int(width.max())
    w = np.zeros((len(ws), n, n), dtype=_F32)
    b = np.zeros((len(ws), n), dtype=_F32)
    for k, (wk, bk) in enumerate(zip(ws, bs)):
        w[k, : wk.shape[0], : wk.shape[1]] = wk
        b[k, : bk.shape[0]] = bk
    return w, b, width


@njit(cache=True, error_model="numpy", inline="always")
def forward(x, w, b, width, buf, out):
    """The network (`pack`ed: w, b, width) at one input row x (n_in,) float32, into out (n_out,)
    float32; buf (2, W) float32 scratch. Plain indexing, no array views: a view made per call
    costs reference counting in compiled code, which made the rollout kernel ~20 % slower."""
    last = w.shape[0] - 1
    for j in range(x.shape[0]):
        buf[1, j] = x[j]
    for k in range(last):  # hidden layers: buf[1 - d] -> buf[d]
        d = k % 2
        for u in range(width[k + 1]):
            buf[d, u] = _F32(0.0)
        for j in range(width[k]):
            hj = buf[1 - d, j]
            for u in range(width[k + 1]):
                buf[d, u] += hj * w[k, j, u]
        for u in range(width[k + 1]):
            buf[d, u] = tanh(buf[d, u] + b[k, u])
    d = 1 - last % 2  # the last layer's input row
    for u in range(width[last + 1]):
        acc = _F32(0.0)
        for j in range(width[last]):
            acc += buf[d, j] * w[last, j, u]
        out[u] = acc + b[last, u]


@njit(cache=True, error_model="numpy")
def forward_rows(x, w, b, width, out):
    """`forward` of every row of x (M, n_in) float32 into out (M, n_out) float32."""
    buf = np.empty((2, w.shape[1]), dtype=np.float32)
    for r in range(x.shape[0]):
        forward(x[r], w, b, width, buf, out[r])
