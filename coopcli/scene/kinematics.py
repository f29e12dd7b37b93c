"""THE integration of a vehicle's motion along its route (one formula for every mover)."""

from __future__ import annotations

import numpy as np

A_FLOOR = 1e-9  # [m/s^2] |a| below this does not stop a vehicle within a step (no division by 0)


def ballistic(v, a, dt):
    """Ballistic update (Treiber & Kanagaraj 2015) of speed v [m/s] under acceleration a [m/s^2]
    over dt [s]: v' = max(v + a dt, 0), ds = (v + v') / 2 tau with tau = dt, or v / -a when the
    vehicle comes to a halt within the step (exact then). Returns (ds [m], v' [m/s]); numpy arrays
    of any shared shape or the scalars of compiled kernels (`scene.step` compiles this function)."""
    v_new = v + a * dt
    tau = np.where(v_new < 0.0, v / np.maximum(-a, A_FLOOR), dt)
    v_new = np.maximum(v_new, 0.0)
    return 0.5 * (v + v_new) * tau, v_new
