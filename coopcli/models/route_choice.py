"""Which route an HDV drives, from what is observable (issue 18, item 5): a small learned classifier,
with the predictor's conservative rule as fallback.

An HDV's candidates are the routes of its entry that still run through its position. Each
candidate c gets a score from a shared 2 x 16 tanh network over `ROUTE_FEATURES`, computed from the
vehicle's observed pose and motion and the candidate's geometry; the route distribution is the
softmax of the scores over the candidates (a discrete choice model), the prediction its most likely
route. Per candidate:

* `lateral`: |lateral offset| [m] of the vehicle from c's centreline (lanes of a multi-lane
  approach, and the path after c parts from the others);
* `heading_error`: |vehicle heading - c's tangent| [rad] at the projected point;
* `yaw_turn`: yaw rate [rad/s] x c's heading change over the next `TURN_AHEAD` = 30 m [rad]
  (> 0: already turning the way c turns);
* `speed_turn`: speed [m/s] x |c's heading change ahead| (turning vehicles slow down);
* `decel_turn`: -acceleration [m/s^2] x |c's heading change ahead|;
* `to_divergence`: [m] along c to where the nearest other candidate leaves it, clipped to
  [-`DIV_CLIP`, `DIV_CLIP`] (before that point the routes share the path);
* `turn_ahead`, `abs_turn`: c's signed and absolute heading change ahead [rad] (the sites' priors
  of left, straight, right).

The fallback rule (the predictor's `interactions.assumed_routes`: the entry's most conflicting
route) is used where the classifier is not given or a vehicle has one candidate only.
`pick_routes` is the one function that chooses each HDV's route.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopcli.geometry.polyline import project
from coopcli.map.scenario import ScenarioMap
from coopcli.models.mlp import MLP

ROUTE_FEATURES = ("lateral", "heading_error", "yaw_turn", "speed_turn", "decel_turn", "to_divergence",
                  "turn_ahead", "abs_turn")
TURN_AHEAD = 30.0  # [m] how far ahead a candidate's turn is measured
DIV_CLIP = 100.0  # [m]
LATERAL_CLIP = 10.0  # [m]
KIND = "route"
MADE_BY = "coop train route"


@dataclass(frozen=True)
class Observed:
    """What is observed of N vehicles at one instant: xy (N, 2) [m], heading (N,) [rad] of the
    motion, yaw_rate (N,) [rad/s], v (N,) [m/s], a (N,) [m/s^2], route (N,) the route they are
    associated with now (any candidate of their entry), s (N,) [m] along it."""

    xy: np.ndarray
    heading: np.ndarray
    yaw_rate: np.ndarray
    v: np.ndarray
    a: np.ndarray
    route: np.ndarray
    s: np.ndarray


MOTION_LAG = 0.5  # [s] between the positions a heading and a yaw rate are taken from
MIN_SPEED = 1.0  # [m/s] below it the heading of the motion is noise: the lane's tangent is taken


def motion(xy_lag2: np.ndarray, xy_lag1: np.ndarray, xy_now: np.ndarray, lag: float = MOTION_LAG,
           fallback: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Heading of the motion (N,) [rad] from the positions (N, 2) `lag` s ago and now, and the
    yaw rate (N,) [rad/s] from the headings of the two spans before; NaN positions or a step
    shorter than lag * MIN_SPEED give `fallback` (N,) heading (default 0) and yaw rate 0."""
    d1, d0 = xy_now - xy_lag1, xy_lag1 - xy_lag2
    h1, h0 = np.arctan2(d1[:, 1], d1[:, 0]), np.arctan2(d0[:, 1], d0[:, 0])
    ok1 = np.isfinite(d1).all(axis=1) & (np.hypot(d1[:, 0], d1[:, 1]) >= lag * MIN_SPEED)
    ok0 = ok1 & np.isfinite(d0).all(axis=1) & (np.hypot(d0[:, 0], d0[:, 1]) >= lag * MIN_SPEED)
    fb = np.zeros(len(xy_now)) if fallback is None else np.asarray(fallback, dtype=float)
    heading = np.where(ok1, h1, fb)
    yaw = np.where(ok0, ((h1 - h0 + np.pi) % (2 * np.pi) - np.pi) / lag, 0.0)
    return heading, yaw


class RouteGeometry:
    """The routes' centrelines and heading profiles; div (R, R) [m]: `labels.events.route_divergence`
    of the map (passed in: it lives above this layer)."""

    def __init__(self, scenario: ScenarioMap, div: np.ndarray) -> None:
        self.routes = scenario.routes
        self.div = np.asarray(div, dtype=float)
        self.heading = [np.unwrap(r.heading) for r in self.routes]

    def tangent(self, route: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(N,) [rad] heading of route[i]'s centreline at s[i]."""
        return np.array([np.interp(si, self.routes[r].s, self.heading[r]) for r, si in zip(route, s)], dtype=float)

    def observe(self, t_all: np.ndarray, x: np.ndarray, y: np.ndarray, v: np.ndarray, a: np.ndarray, s: np.ndarray,
                route: np.ndarray, veh: np.ndarray, f: int, lag: float = MOTION_LAG) -> Observed:
        """`Observed` of the tracks veh at frame f of per-track arrays (tracks, frames) (NaN where
        absent; x, y raw positions [m], v, a, s smoothed; route (tracks,)), only from frames <= f."""
        dt = float(np.median(np.diff(t_all))) if len(t_all) > 1 else lag
        k = max(int(round(lag / max(dt, 1e-6))), 1)

        def at(g: int) -> np.ndarray:
            if g < 0:
                return np.full((len(veh), 2), np.nan)
            return np.column_stack([x[veh, g], y[veh, g]])

        r = route[veh]
        h, yaw = motion(at(f - 2 * k), at(f - k), at(f), k * dt, self.tangent(r, s[veh, f]))
        return Observed(at(f), h, yaw, v[veh, f], np.nan_to_num(a[veh, f]), r, s[veh, f])

    def features(self, obs: Observed, cand: np.ndarray) -> np.ndarray:
        """(N, R, F) features of every (vehicle, candidate) (zeros where cand (N, R) is False)."""
        n, n_r = cand.shape
        out = np.zeros((n, n_r, len(ROUTE_FEATURES)))
        for c in range(n_r):
            rows = np.nonzero(cand[:, c])[0]
            if not len(rows):
                continue
            r = self.routes[c]
            s_c, lat = project(r.centerline, r.s, obs.xy[rows])
            h = np.interp(s_c, r.s, self.heading[c])
            turn = np.interp(s_c + TURN_AHEAD, r.s, self.heading[c]) - h
            err = np.abs((obs.heading[rows] - h + np.pi) % (2 * np.pi) - np.pi)
            others = cand[rows].copy()
            others[:, c] = False
            d = np.where(others, self.div[c][None, :], np.inf)
            to_div = np.clip(np.nan_to_num(d.min(axis=1), nan=np.inf) - s_c, -DIV_CLIP, DIV_CLIP)
            out[rows, c] = np.column_stack([
                np.minimum(np.abs(lat), LATERAL_CLIP), err, obs.yaw_rate[rows] * turn, obs.v[rows] * np.abs(turn),
                -obs.a[rows] * np.abs(turn), to_div, turn, np.abs(turn)])
        return out


@dataclass(frozen=True)
class RouteChoiceModel:
    """The classifier: net maps ROUTE_FEATURES (F,) to a score; softmax over the candidates."""

    net: MLP

    def __post_init__(self) -> None:
        if self.net.n_in != len(ROUTE_FEATURES):
            raise ValueError(f"the route classifier takes {len(ROUTE_FEATURES)} inputs, network has {self.net.n_in}")

    def probabilities(self, x: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """(N, R) route distribution over the candidates cand (N, R) from features x (N, R, F)."""
        score = np.asarray(self.net(x.reshape(-1, x.shape[-1])), dtype=float)[:, 0].reshape(cand.shape)
        score = np.where(cand, score, -np.inf)
        score -= score.max(axis=1, keepdims=True)
        p = np.where(cand, np.exp(score), 0.0)
        return p / np.maximum(p.sum(axis=1, keepdims=True), 1e-300)


def pick_routes(model: RouteChoiceModel | None, geometry: RouteGeometry, obs: Observed, cand: np.ndarray,
                rule: np.ndarray) -> np.ndarray:
    """THE choice of each HDV's route (N,): the classifier's most likely candidate; the rule's route
    `rule` (N,) where there is no classifier or a vehicle has fewer than two candidates."""
    rule = np.asarray(rule, dtype=np.intp)
    several = cand.sum(axis=1) >= 2
    if model is None or not several.any():
        return rule
    p = model.probabilities(geometry.features(obs, cand), cand)
    return np.where(several, np.argmax(p, axis=1), rule).astype(np.intp)


def save_route_model(out_dir: Path, model: RouteChoiceModel, meta: dict) -> None:
    from coopcli.models.model_files import write_mlp_files  # noqa: PLC0415

    write_mlp_files(out_dir, model.net, {"kind": KIND, "features": list(ROUTE_FEATURES),
                                         "output": "score; softmax over the candidate routes", **meta})


def load_route_model(model_dir: Path) -> tuple[RouteChoiceModel, dict]:
    from coopcli.models.model_files import read_mlp_files  # noqa: PLC0415

    net, meta = read_mlp_files(model_dir, {KIND: (ROUTE_FEATURES,)}, MADE_BY)
    return RouteChoiceModel(net), meta
