"""What `coop` can generate (`GeneratedKind`) and the parameters of every generated scene."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class GeneratedKind(enum.Enum):
    """Parametric scene kinds; the values are the CLI names."""

    MAIN_ROAD = "main-road"  # 4-arm intersection, main road east-west, signs 306 / 205
    T_JUNCTION = "t-junction"  # main road east-west, side road from the south
    RIGHT_BEFORE_LEFT = "right-before-left"  # 4-arm intersection without priority or signs
    ROUNDABOUT_3 = "roundabout-3"
    ROUNDABOUT_4 = "roundabout-4"
    ROUNDABOUT_5 = "roundabout-5"
    ROUNDABOUT_TWO_LANE = "roundabout-two-lane"  # 4 arms, two ring lanes (entries onto and exits from both)
    ROUNDABOUT_JUNCTION = "roundabout-junction"  # 4-arm roundabout whose east arm leads to a nearby T-junction
    NARROWING = "narrowing"  # two-lane road with a single shared (bidirectional) lane in the middle


@dataclass(frozen=True)
class GenerateParams:
    """Geometry and rules of a generated scene. Metres, radians; the speed limit in km/h as written.

    The scene centre is the origin of the map frame (a local tmerc around `origin_lat`/`origin_lon`).
    """

    lane_width: float = 3.5  # [m] every lane of arm/approach roads and intersection connecting roads
    arm_length: float = 100.0  # [m] scene centre to the outer end of every arm (routes reach >= 80 m upstream)
    speed_limit_kmh: float = 50.0  # [km/h] written as <speed max=... unit="km/h"/> on every road
    junction_half_size: float = 10.0  # [m] intersections: scene centre to where the arm roads end
    roundabout_radius: float = 14.0  # [m] scene centre to the centreline of the ring lane
    ring_lane_width: float = 4.0  # [m] ring lane; inner radius = radius - width/2, outer = radius + width/2
    roundabout_entry_distance: float = 26.0  # [m] scene centre to where the arm roads end (entry junctions)
    roundabout_junction_half_angle: float = math.radians(25.0)  # [rad] ring arc each side of an arm in its junction
    two_lane_inner_radius: float = 14.0  # [m] two-lane roundabout: scene centre to the ring's inner edge
    two_lane_entry_distance: float = 40.0  # [m] two-lane roundabout: scene centre to where the arm roads end
    nearby_junction_distance: float = 150.0  # [m] roundabout-junction: roundabout centre to the T-junction's centre
    narrowing_road_length: float = 200.0  # [m] total length of the narrowing scene, centred on the origin
    narrowing_length: float = 30.0  # [m] the single shared lane in the middle
    narrowing_lane_width: float = 3.5  # [m] width of the shared (bidirectional) lane
    taper_length: float = 10.0  # [m] approach lanes narrow (cubic) over this length before the shared lane
    origin_lat: float = 50.78  # [deg] geodetic origin of the local tmerc frame
    origin_lon: float = 6.06  # [deg]

    def __post_init__(self) -> None:
        positive = (
            "lane_width", "arm_length", "speed_limit_kmh", "junction_half_size", "roundabout_radius",
            "ring_lane_width", "roundabout_entry_distance", "roundabout_junction_half_angle",
            "narrowing_road_length", "narrowing_length", "narrowing_lane_width", "taper_length",
            "two_lane_inner_radius", "two_lane_entry_distance", "nearby_junction_distance",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if not -90.0 <= self.origin_lat <= 90.0 or not -180.0 <= self.origin_lon <= 180.0:
            raise ValueError(f"origin ({self.origin_lat}, {self.origin_lon}) is not a geodetic position")
        if self.junction_half_size <= self.lane_width:
            raise ValueError(
                f"junction_half_size ({self.junction_half_size} m) must exceed lane_width ({self.lane_width} m):"
                " right-turn lanes would have no inner radius"
            )
        if self.arm_length <= max(self.junction_half_size, self.roundabout_entry_distance):
            raise ValueError(
                f"arm_length ({self.arm_length} m) must exceed junction_half_size and roundabout_entry_distance"
            )
        if self.roundabout_radius - self.ring_lane_width / 2.0 <= 0.0:
            raise ValueError("roundabout_radius must exceed half the ring_lane_width (inner radius > 0)")
        if self.roundabout_junction_half_angle >= math.pi / 5.0:
            raise ValueError(
                "roundabout_junction_half_angle must be below pi/5 so the 5-arm roundabout keeps ring roads"
                f" between its junctions, got {self.roundabout_junction_half_angle}"
            )
        turn_radius = self.roundabout_turn_radius
        if turn_radius is None or turn_radius <= max(self.lane_width, self.ring_lane_width):
            raise ValueError(
                "roundabout entry/exit curve does not fit: increase roundabout_entry_distance or"
                " roundabout_junction_half_angle, or decrease the lane widths"
            )
        outer = self.two_lane_inner_radius + self.ring_lane_width
        if self.two_lane_entry_distance <= outer / math.cos(self.roundabout_junction_half_angle) + self.lane_width:
            raise ValueError("two_lane_entry_distance must leave room for the entry curve onto the outer ring lane")
        if self.two_lane_entry_distance >= self.arm_length:
            raise ValueError("two_lane_entry_distance must be below arm_length")
        link = self.nearby_junction_distance - self.arm_length - self.roundabout_entry_distance
        if link <= 0.0:
            raise ValueError(
                "nearby_junction_distance must exceed arm_length + roundabout_entry_distance (the link road between"
                " the roundabout and the T-junction needs a length)"
            )
        if self.narrowing_road_length <= self.narrowing_length + 2.0 * self.taper_length:
            raise ValueError("narrowing_road_length must exceed narrowing_length + 2 * taper_length")
        if self.narrowing_lane_width > 2.0 * self.lane_width:
            raise ValueError("narrowing_lane_width must not exceed the two approach lanes together")

    @property
    def ring_inner_radius(self) -> float:
        """[m] inner edge of the ring lane (the ring roads' reference line)."""
        return self.roundabout_radius - self.ring_lane_width / 2.0

    @property
    def ring_outer_radius(self) -> float:
        """[m] outer edge of the ring lane."""
        return self.roundabout_radius + self.ring_lane_width / 2.0

    @property
    def roundabout_turn_radius(self) -> float | None:
        """[m] radius of the reference line of the entry/exit curves, None when they do not fit.

        In an arm's frame the ring tangent at the junction edge meets the arm axis at
        rho / cos(alpha) from the centre; the curve turns by pi/2 - alpha.
        """
        rho, alpha = self.ring_inner_radius, self.roundabout_junction_half_angle
        tangent_ring = rho * math.tan(alpha)
        tangent_arm = self.roundabout_entry_distance - rho / math.cos(alpha)
        if tangent_arm <= 0.0:
            return None
        return min(tangent_ring, tangent_arm) / math.tan((math.pi / 2.0 - alpha) / 2.0)
