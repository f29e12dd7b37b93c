"""Human drivers of the simulation: IDM with per-driver parameters, stochastic gap acceptance,
reaction time and perception noise. Deliberately NOT the planner's prediction model.

Every per-driver parameter is drawn once per scenario seed from a clipped normal distribution
(the SUMO `normc` convention: draw N(mean, sd), clip to [lo, hi]):

* desired speed factor (v0 = factor * speed limit): N(1.0, 0.1) in [0.8, 1.2]. SUMO's default
  `speedFactor` is normc(1, 0.1, 0.2, 2) (SUMO docs, "Vehicle Type Parameter Defaults"); the bounds
  are narrowed for urban approaches to a junction.
* IDM time headway T: N(1.2, 0.3) s in [0.7, 2.0] s: the range of IDM fits to real trajectories,
  Kesting & Treiber 2008, "Calibrating car-following models by using trajectory data", TRR 2088
  (T 0.7 to 1.6 s), centred a little above the city value 1.0 s of Treiber & Kesting 2013, Tab. 11.2.
* critical gap t_c: N(5.0, 0.8) s in [3.5, 7.5] s: HCM 2010 (TRB) base values 4.1 to 6.2 s by
  movement, roundabout entry 5.19 s; spread of individual critical gaps around 0.6 to 1 s as
  estimated by Brilon, Koenig & Troutbeck 1999, "Useful estimation procedures for critical gaps",
  Transp. Res. A 33. Follow-up time t_f = 0.6 t_c (HCM 2010: 3.19 s / 5.19 s at roundabouts).
* reaction time: N(0.6, 0.2) s in [0.3, 1.0] s: the driver applies the acceleration it decided
  that long ago (Treiber, Kesting & Helbing 2006, "Delays, inaccuracies and anticipation in
  microscopic traffic models", Physica A 360: IDM-like drivers stay collision-free for reaction
  times below about the time headway). Rounded to whole simulation steps.
* perception noise V_s: N(0.05, 0.02) in [0, 0.1]: the relative error of estimated distances, as in
  the Human Driver Model of the same paper: perceived distance = true distance * exp(V_s * w(t)),
  w a unit-variance Ornstein-Uhlenbeck (Wiener) process with correlation time 20 s (their value).
  Gap acceptance sees the noisy distance of the approaching vehicle, so it is stochastic.

IDM a = 1.0 m/s^2, b = 1.5 m/s^2, s0 = 2 m, delta = 4 are the Treiber & Kesting 2013 city values,
b_max = 9 m/s^2 the physical braking limit (as in `coopcli.models.idm`).

Two departures of real drivers from the time-based critical-gap rule, both off (0) by default so
the simulation experiments keep the model above; `coop synth-dataset` turns both on
(`SynthParams.hdv()` in `coopcli.experiments.synth_dataset`), because recordings made by the rule
itself cannot show whether a learned gap model does better than that rule:

* distance weight w (`gap_distance_weight`): drivers judge an approaching vehicle partly by its
  distance, not only by its time to arrival. Davis & Swenson 2004, "Field study of gap acceptance
  by left-turning drivers", TRR 1899: distance to the oncoming vehicle was the most reliable
  predictor of the choice, and the probability of accepting a gap of given duration grows with the
  oncoming speed. Here the driver judges j's speed as the weighted geometric mean of j's true
  speed and a reference speed, v_judged = v_j^(1 - w) * v_ref^w, v_ref = `gap_reference_speed` =
  50 km/h (the urban limit, where time and distance judgement agree): the gap is accepted when
  d_j >= (t_reach + t_c) * v_j^(1 - w) * v_ref^w, a blend of a time and a distance criterion. A
  vehicle slower than v_ref is judged to arrive sooner than it does, a faster one later. A constant
  v_ref, not j's own speed limit: the driver judges what it sees (distance and motion).
* impatience (`impatience` [s/s]): while a driver stands at its halt line yielding, its critical
  gap shrinks by this much per second waited, down to its follow-up time t_f. Field studies find
  that accepted gaps shorten with waiting time and with the number of gaps rejected (e.g. Zhou,
  Ivan, Garder & Ravishanker 2017, "Gap acceptance for left turns from the major road at
  unsignalized intersections", Transport 32; Mahmassani & Sheffi 1981, "Using gap sequences to
  estimate gap acceptance functions", Transp. Res. B 15).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class ClippedNormal:
    """N(mean, sd) clipped to [lo, hi]."""

    mean: float
    sd: float
    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (self.sd >= 0 and self.lo <= self.mean <= self.hi):
            raise ValueError(f"ClippedNormal needs sd >= 0 and lo <= mean <= hi, got {self}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.clip(rng.normal(self.mean, self.sd, n), self.lo, self.hi)


@dataclass(frozen=True)
class HDVParams:
    """Distributions of the per-driver parameters and the shared constants (sources: module docstring)."""

    speed_factor: ClippedNormal = ClippedNormal(1.0, 0.1, 0.8, 1.2)  # [-]
    time_headway: ClippedNormal = ClippedNormal(1.2, 0.3, 0.7, 2.0)  # [s]
    critical_gap: ClippedNormal = ClippedNormal(5.0, 0.8, 3.5, 7.5)  # [s]
    reaction_time: ClippedNormal = ClippedNormal(0.6, 0.2, 0.3, 1.0)  # [s]
    perception_noise: ClippedNormal = ClippedNormal(0.05, 0.02, 0.0, 0.1)  # [-] V_s
    follow_up_ratio: float = 0.6  # [-] t_f / t_c (HCM 2010)
    noise_correlation: float = 20.0  # [s] of the Wiener process (Treiber et al. 2006)
    a: float = 1.0  # [m/s^2] IDM max acceleration (Treiber & Kesting 2013, Tab. 11.2)
    b: float = 1.5  # [m/s^2] IDM comfortable deceleration (same)
    s0: float = 2.0  # [m] IDM standstill gap (same)
    delta: float = 4.0  # [-]
    b_max: float = 9.0  # [m/s^2] braking limit
    stop_margin: float = 1.0  # [m] halt this far before a line
    a_reach: float = 1.5  # [m/s^2] acceleration assumed for the own time to reach the stop line
    v_floor_major: float = 0.1  # [m/s] speed floor of the prioritized vehicle in its arrival time
    gap_distance_weight: float = 0.0  # [-] w in v_judged = v^(1-w) v_ref^w (0: time-based rule)
    gap_reference_speed: float = 50.0 / 3.6  # [m/s] v_ref: time and distance judgement agree here
    impatience: float = 0.0  # [s/s] critical gap lost per second standing at the line (0: none)

    def __post_init__(self) -> None:
        if not (0 < self.follow_up_ratio <= 1 and self.noise_correlation > 0):
            raise ValueError("follow_up_ratio must be in (0, 1], noise_correlation > 0")
        if not (self.a > 0 and self.b > 0 and self.b_max >= self.b and self.s0 >= 0 and self.delta > 0):
            raise ValueError("HDVParams needs a, b, delta > 0, s0 >= 0, b_max >= b")
        if not 0.0 <= self.gap_distance_weight <= 1.0:
            raise ValueError(f"gap_distance_weight must be in [0, 1], got {self.gap_distance_weight}")
        if self.impatience < 0:
            raise ValueError(f"impatience must be >= 0 s/s, got {self.impatience}")
        if not self.gap_reference_speed > 0:
            raise ValueError(f"gap_reference_speed must be > 0 m/s, got {self.gap_reference_speed}")

    def digest(self) -> str:
        """Short hash of the parameters (recorded in SimRun.meta)."""
        return hashlib.sha256(repr(sorted(asdict(self).items())).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class HDVDraw:
    """Per-driver values (N,): speed_factor, T [s], t_c [s], t_f [s], reaction [s], noise V_s."""

    speed_factor: np.ndarray
    T: np.ndarray
    t_c: np.ndarray
    t_f: np.ndarray
    reaction: np.ndarray
    noise: np.ndarray


def draw_hdv(p: HDVParams, rng: np.random.Generator, n: int) -> HDVDraw:
    """Draw n drivers (always in this order, so one seed gives the same drivers)."""
    f = p.speed_factor.draw(rng, n)
    t = p.time_headway.draw(rng, n)
    tc = p.critical_gap.draw(rng, n)
    rt = p.reaction_time.draw(rng, n)
    vs = p.perception_noise.draw(rng, n)
    return HDVDraw(speed_factor=f, T=t, t_c=tc, t_f=p.follow_up_ratio * tc, reaction=rt, noise=vs)


def judged_speed(v: np.ndarray, p: HDVParams) -> np.ndarray:
    """[m/s] (N,) the speed at which a human driver judges each vehicle to approach its zone:
    max(v, v_floor_major)^(1 - w) * v_ref^w (module docstring); exactly the floored v for w = 0."""
    vf = np.maximum(v, p.v_floor_major)
    w = p.gap_distance_weight
    if w == 0.0:
        return vf
    return vf ** (1.0 - w) * p.gap_reference_speed ** w


def critical_gap_now(t_c: np.ndarray, t_f: np.ndarray, t_wait: np.ndarray, p: HDVParams) -> np.ndarray:
    """[s] (N,) the critical gap after standing `t_wait` [s] at the halt line: t_c - impatience *
    t_wait, not below t_f (module docstring); t_c itself without impatience."""
    if p.impatience == 0.0:
        return t_c
    return np.maximum(t_c - p.impatience * t_wait, np.minimum(t_f, t_c))


class PerceptionNoise:
    """w (N,): unit-variance Ornstein-Uhlenbeck processes, one per driver, advanced each step. The
    innovations of n_steps steps are drawn up front (the same stream as one draw per step), so that
    several runs' processes advance as one array (`joined`)."""

    def __init__(self, rng: np.random.Generator, n: int, dt: float, tau: float, n_steps: int) -> None:
        self.decay = float(np.exp(-dt / tau))
        self.kick = float(np.sqrt(1.0 - self.decay ** 2))
        self.w = rng.standard_normal(n)
        self.eps = rng.standard_normal((n_steps, n))
        self.k = 0

    @classmethod
    def joined(cls, parts: list[PerceptionNoise]) -> PerceptionNoise:
        """The processes of several runs (same dt and tau) side by side, at their current step."""
        out = cls.__new__(cls)
        out.decay, out.kick, out.k = parts[0].decay, parts[0].kick, parts[0].k
        out.w = np.concatenate([p.w for p in parts])
        out.eps = np.concatenate([p.eps for p in parts], axis=1)
        return out

    def step(self) -> np.ndarray:
        self.w = self.w * self.decay + self.kick * self.eps[self.k]
        self.k += 1
        return self.w
