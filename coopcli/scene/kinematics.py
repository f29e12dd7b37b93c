"""THE integration of a vehicle's motion along its route (one formula for every mover)."""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload

A_FLOOR = 1e-9  # [m/s^2] |a| below this does not stop a vehicle within a step (no division by 0)


def select(cond, x, y):
    """np.where(cond, x, y) for arrays; `x if cond else y` for the scalars of compiled kernels (numba's
    np.where on scalars allocates a 0-d array: ~150 ns, which made it the most expensive line of the step)."""
    return np.where(cond, x, y)


@overload(select, inline="always")
def _select_compiled(cond, x, y):
    if isinstance(cond, types.Boolean):
        return lambda cond, x, y: x if cond else y
    return lambda cond, x, y: np.where(cond, x, y)


def like(x, c):
    """The constant c in the precision of x: numpy keeps float32 arrays float32 under a Python float
    already (NEP 50), so c as it is; compiled, c as a float32 when x is a float32 scalar (numba would
    promote x to float64: the float32 kernel of `prediction.rollout_numba` then rounds as numpy does)."""
    return c


@overload(like, inline="always")
def _like_compiled(x, c):
    if isinstance(x, types.Float) and x.bitwidth == 32:
        return lambda x, c: np.float32(c)
    return lambda x, c: c


def ballistic(v, a, dt):
    """Ballistic update (Treiber & Kanagaraj 2015) of speed v [m/s] under acceleration a [m/s^2]
    over dt [s]: v' = max(v + a dt, 0), ds = (v + v') / 2 tau with tau = dt, or v / -a when the
    vehicle comes to a halt within the step (exact then). Returns (ds [m], v' [m/s]); numpy arrays
    of any shared shape or the scalars of compiled kernels (`scene.step` compiles this function),
    in the precision of v, a and dt (float64, or float32 throughout)."""
    v_new = v + a * dt
    tau = select(v_new < 0.0, v / np.maximum(-a, like(a, A_FLOOR)), dt)
    v_new = np.maximum(v_new, like(v, 0.0))
    return like(v, 0.5) * (v + v_new) * tau, v_new


def can_stop(v, d, b):
    """A vehicle at v [m/s] can stop within d [m] braking at b [m/s^2]: v^2 <= 2 b d (numpy arrays of
    any shared shape or the scalars of compiled kernels; d <= 0 only at v = 0)."""
    return v * v <= 2.0 * b * d
