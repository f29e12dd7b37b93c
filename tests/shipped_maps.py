"""The shipped scenario maps, listed by name. Tests parametrised over them fail when one is missing
(a glob would silently drop it); `test_real_maps.py` checks that the list and maps/ agree."""

from __future__ import annotations

from tests.conftest import REPO

GENERATED = ("main-road", "narrowing", "right-before-left", "roundabout-3", "roundabout-4", "roundabout-5", "t-junction")
REAL = ("ind/bendplatz", "ind/frankenburg", "ind/heckstrasse", *(f"opendd/rdb{k}" for k in range(1, 8)))
SHIPPED_MAPS = [REPO / "maps" / f"{n}.json" for n in GENERATED] + [REPO / "maps" / "real" / f"{n}.json" for n in REAL]


def found_maps() -> set:
    """The scenario maps actually in maps/ (what a glob finds)."""
    return set(REPO.glob("maps/*.json")) | set(REPO.glob("maps/real/*/*.json"))
