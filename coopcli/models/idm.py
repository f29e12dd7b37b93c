"""The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000) for all vehicles as one expression.

Defaults: the "city traffic" parameter set of Treiber & Kesting, *Traffic Flow Dynamics*
(Springer 2013), Table 11.2: T = 1.0 s, s0 = 2 m, delta = 4, a = 1.0 m/s^2, b = 1.5 m/s^2.
The desired speed v0 is not a parameter: it is the route's speed limit at the vehicle.
A stop line the vehicle must stop at is a standing virtual leader placed `stop_margin` metres
before the line. Accelerations are clipped to [-b_max, a_max_clip]: b_max = 9 m/s^2 is the
braking limit of a car on dry asphalt (about 0.9 g), not an IDM parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.models.protocol import AccFeatures


@dataclass(frozen=True)
class IDMParams:
    a: float = 1.0  # [m/s^2] maximum acceleration (Treiber & Kesting 2013, Tab. 11.2, city)
    b: float = 1.5  # [m/s^2] comfortable deceleration (same source)
    T: float = 1.0  # [s] desired time gap (same source)
    s0: float = 2.0  # [m] minimum gap at standstill (same source)
    delta: float = 4.0  # [-] acceleration exponent (Treiber et al. 2000)
    b_max: float = 9.0  # [m/s^2] physical braking limit (dry asphalt, ~0.9 g)
    stop_margin: float = 1.0  # [m] a vehicle that must stop halts its front this far before the line

    def __post_init__(self) -> None:
        for name in ("a", "b", "T", "delta", "b_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"IDMParams.{name} must be > 0, got {getattr(self, name)}")
        if self.s0 < 0 or self.stop_margin < 0:
            raise ValueError("IDMParams.s0 and stop_margin must be >= 0")
        if self.b_max < self.b:
            raise ValueError(f"IDMParams.b_max ({self.b_max}) must be >= b ({self.b})")


def idm_acceleration(v, v0, gap, v_lead, a, b, T, s0, b_max, delta=4.0):
    """THE IDM formula [m/s^2], clipped at -b_max: for numpy arrays of any (shared) shape and for the
    scalars of compiled kernels (`coopcli.scene.step` compiles this very function).

    v, v0 [m/s] speed and desired speed; gap [m] bumper to bumper to the (possibly virtual) leader,
    huge where there is none; v_lead [m/s]; a, b [m/s^2]; T [s]; s0 [m]; b_max [m/s^2]; delta [-]."""
    r = v / np.maximum(v0, 0.1)
    r = r * r
    free = r * r if delta == 4.0 else r ** (0.5 * delta)
    s_star = np.maximum(v * (T + (v - v_lead) / (2.0 * np.sqrt(a * b))), 0.0) + s0
    q = s_star / np.maximum(gap, 0.01)
    return np.maximum(a * (1.0 - free - q * q), -b_max)


def idm_accel(p: IDMParams, v: np.ndarray, v0: np.ndarray, gap: np.ndarray, v_lead: np.ndarray,
              has_lead: np.ndarray | None = None) -> np.ndarray:
    """`idm_acceleration` with the parameters p, for arrays of any (shared) shape.

    gap [m] is +inf (or any huge value) where there is no leader; has_lead: optional mask, False
    means free road (the leader is ignored there)."""
    if has_lead is not None:
        gap = np.where(has_lead, gap, np.inf)
    return idm_acceleration(np.asarray(v), v0, gap, v_lead, p.a, p.b, p.T, p.s0, p.b_max, p.delta)


@dataclass(frozen=True)
class IDM:
    """IDM as an `AccelModel`: the leader is the nearer of the vehicle ahead and the stop line
    (when the gap decision says stop)."""

    params: IDMParams = IDMParams()
    inputs = frozenset({"d_halt", "v", "v_max", "d_lead", "v_lead"})

    def accel(self, f: AccFeatures) -> np.ndarray:
        p = self.params
        if f.d_halt is not None:
            # fast path: d_halt and d_lead are huge where nothing applies, no masks needed
            d_line = f.d_halt + (p.s0 - p.stop_margin)
            gap = np.minimum(d_line, f.d_lead)
            v_lead = f.v_lead * (f.d_lead <= d_line)
            return idm_accel(p, f.v, f.v_max, gap, v_lead)
        # the line as a standing leader, halting stop_margin before it; +inf where no stop applies
        d_line = np.where(f.must_stop & f.has_stop, f.d_stop + (p.s0 - p.stop_margin), np.inf)
        d_lead = np.where(f.has_lead, f.d_lead, np.inf)
        use_line = d_line < d_lead
        gap = np.minimum(d_line, d_lead)
        v_lead = f.v_lead * ~use_line
        return idm_accel(p, f.v, f.v_max, gap, v_lead)
