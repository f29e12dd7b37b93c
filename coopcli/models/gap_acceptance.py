"""Rule-based gap acceptance: critical gap and follow-up time.

Vehicle i (yielding) accepts the gap in front of a prioritized vehicle j when j arrives at its
stop line no sooner than `critical_gap` after i would reach its own stop line:

    t_arr_j >= t_reach_i + t_c,   t_arr_j = max(d_stop_j, 0) / max(v_j, v_floor_major),
                                  t_reach_i = (sqrt(v_i^2 + 2 a_reach d) - v_i) / a_reach, d = max(d_stop_i, 0),

(t_reach_i: the time to cover d from speed v_i accelerating at a_reach; a driver waiting a few
metres before a zone, e.g. a left turner at the centre, needs seconds, not d / v, to get there)

and never while j is inside the zone (d_stop_j <= 0). When i's leader is inside the zone (i
follows a vehicle into the same gap) the follow-up time t_f replaces t_c.

Defaults: t_c = 5.0 s, t_f = 3.0 s. Sources: HCM 2010 (TRB), ch. 21, single-lane roundabout
entry: critical headway 5.19 s, follow-up 3.19 s; ch. 19, two-way stop control, minor-street
right turn 6.2 s / 3.3 s and major-street left turn 4.1 s / 2.2 s. One value between the
roundabout and minor-street values for all scene kinds; urban drivers accept shorter gaps than
the rural HCM base values, so the lower end of the range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.models.protocol import GapFeatures


@dataclass(frozen=True)
class GapAcceptanceParams:
    critical_gap: float = 5.0  # [s] t_c (HCM 2010 ch. 21: 5.19 s roundabout entry)
    follow_up: float = 3.0  # [s] t_f (HCM 2010 ch. 21: 3.19 s)
    v_floor_major: float = 0.1  # [m/s] speed floor of j in its arrival time (a standing j arrives late)
    a_reach: float = 1.5  # [m/s^2] acceleration assumed for i's time to reach its stop line

    def __post_init__(self) -> None:
        if not (self.critical_gap > 0 and self.follow_up > 0):
            raise ValueError("critical_gap and follow_up must be > 0 s")
        if self.follow_up > self.critical_gap:
            raise ValueError(f"follow_up ({self.follow_up} s) must not exceed critical_gap ({self.critical_gap} s)")
        if not (self.v_floor_major > 0 and self.a_reach > 0):
            raise ValueError("v_floor_major and a_reach must be > 0")


def reach_time(v, d, a_reach):
    """[s] time to cover d [m] (negative: 0) from speed v [m/s] accelerating at a_reach [m/s^2]
    (arrays or compiled-kernel scalars)."""
    return (np.sqrt(v * v + 2.0 * a_reach * np.maximum(d, 0.0)) - v) / a_reach


def rule_accepts(d_stop_j, v_j, t_reach_i, t_need):
    """THE critical-gap rule: j, d_stop_j [m] before its stop line at (judged, floored) speed v_j
    [m/s], arrives no sooner than t_reach_i + t_need [s] (t_c, or t_f behind a leader in the zone),
    multiplied out by v_j. Never while j is inside (d_stop_j <= 0). Arrays or kernel scalars."""
    return np.maximum(d_stop_j, 0.0) >= (t_reach_i + t_need) * v_j


@dataclass(frozen=True)
class RuleGapAcceptance:
    """The rule above as a `GapModel`."""

    params: GapAcceptanceParams = GapAcceptanceParams()

    inputs = frozenset({"d_stop_i", "v_i", "d_stop_j", "v_j", "follow_up"})

    def accept_gap(self, g: GapFeatures) -> np.ndarray:
        p = self.params
        t_need = p.critical_gap - (p.critical_gap - p.follow_up) * g.follow_up
        return rule_accepts(g.d_stop_j, np.maximum(g.v_j, p.v_floor_major), reach_time(g.v_i, g.d_stop_i, p.a_reach),
                            t_need)
