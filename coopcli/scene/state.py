"""The vehicles of a scene as one struct of arrays along routes.

Convention: `s` is the arc length of the vehicle's *centre* on its route (as in drone datasets);
the front bumper is at s + length/2, the rear at s - length/2. Position and heading come from
(route, s) through `SceneIndex.pose`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SLOW_SPEED = 10.0 / 3.6  # [m/s] below this a vehicle accumulates t_slow (DESIGN.md: 10 km/h)


@dataclass(frozen=True)
class SceneState:
    """N vehicles (one scene, shared by every candidate of a batch).

    route (N,) int: route index the vehicle drives (HDV: see `candidate_routes`).
    s (N,) [m] centre arc length on `route`, v (N,) [m/s] >= 0, a (N,) [m/s^2].
    length (N,), width (N,) [m]. is_cav (N,) bool. t_slow (N,) [s] time since the vehicle fell
    below 10 km/h (0 when faster). candidate_routes (N, R) bool: routes the vehicle may take from
    its lane (CAV: exactly its route; HDV: every route from its lane, unknown to everyone).
    nc (N, N) bool: nc[i, j] = CAV i does not yield to CAV j (j is on i's non-conflicting list).
    valid (N,) bool: the slot holds a vehicle.
    """

    route: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    length: np.ndarray
    width: np.ndarray
    is_cav: np.ndarray
    t_slow: np.ndarray
    candidate_routes: np.ndarray
    nc: np.ndarray
    valid: np.ndarray

    @property
    def n(self) -> int:
        return len(self.s)

    def validate(self, n_routes: int | None = None) -> SceneState:
        """Raise ValueError on inconsistent shapes or values; return self."""
        n = len(self.s)
        for name in ("route", "v", "a", "length", "width", "is_cav", "t_slow", "valid"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"SceneState.{name} must be ({n},), got {np.shape(getattr(self, name))}")
        if self.nc.shape != (n, n):
            raise ValueError(f"SceneState.nc must be ({n}, {n}), got {self.nc.shape}")
        if self.candidate_routes.ndim != 2 or self.candidate_routes.shape[0] != n:
            raise ValueError(f"SceneState.candidate_routes must be ({n}, R), got {self.candidate_routes.shape}")
        r = self.candidate_routes.shape[1]
        if n_routes is not None and r != n_routes:
            raise ValueError(f"candidate_routes has {r} routes, the map {n_routes}")
        v = self.valid
        if np.any((self.route[v] < 0) | (self.route[v] >= r)):
            raise ValueError("route index outside the map's routes")
        if not np.all(self.candidate_routes[v, self.route[v]]):
            raise ValueError("a vehicle's route must be among its candidate routes")
        cav = v & self.is_cav
        if np.any(self.candidate_routes[cav].sum(axis=1) != 1):
            raise ValueError("a CAV has exactly one candidate route (its own)")
        for name in ("s", "v", "a", "length", "width", "t_slow"):
            if not np.all(np.isfinite(getattr(self, name)[v])):
                raise ValueError(f"SceneState.{name} has non-finite values")
        if np.any(self.v[v] < 0) or np.any(self.t_slow[v] < 0):
            raise ValueError("v and t_slow must be >= 0")
        if np.any(self.length[v] <= 0) or np.any(self.width[v] <= 0):
            raise ValueError("length and width must be > 0")
        if np.any(self.nc & ~(cav[:, None] & cav[None, :])):
            raise ValueError("nc lists hold CAVs only (nc[i, j] needs CAVs i and j)")
        return self


def make_state(
    route,
    s,
    v,
    n_routes: int,
    *,
    a=None,
    length=4.5,
    width=1.8,
    is_cav=True,
    t_slow=0.0,
    candidate_routes=None,
    nc=None,
) -> SceneState:
    """Build a validated SceneState from per-vehicle values (scalars broadcast); defaults: a car
    4.5 m x 1.8 m, CAV, a = 0, t_slow = 0, candidate routes = own route, empty NC lists."""
    route = np.asarray(route, dtype=np.intp)
    n = len(route)

    def arr(x, dtype=float):
        return np.broadcast_to(np.asarray(x, dtype=dtype), (n,)).copy()

    if candidate_routes is None:
        candidate_routes = np.zeros((n, n_routes), dtype=bool)
        candidate_routes[np.arange(n), route] = True
    return SceneState(
        route=route,
        s=arr(s),
        v=arr(v),
        a=arr(0.0 if a is None else a),
        length=arr(length),
        width=arr(width),
        is_cav=arr(is_cav, bool),
        t_slow=arr(t_slow),
        candidate_routes=np.asarray(candidate_routes, dtype=bool),
        nc=np.zeros((n, n), dtype=bool) if nc is None else np.asarray(nc, dtype=bool),
        valid=np.ones(n, dtype=bool),
    ).validate(n_routes)
