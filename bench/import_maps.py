"""Time `import_map` on every real map in ../shared/maps and on the shipped maps/*.xodr.

    .venv/bin/python bench/import_maps.py [--maps DIR] [--repeat N]

Each map is imported once as a warm-up, then N times (default 3); the best time counts. The run
is pinned to one core: the script re-executes itself under `taskset -c 0` when taskset exists
(and with the BLAS/OpenMP thread pools set to 1), so figures compare across machines with many
cores. Without taskset it runs unpinned and says so.

Prints a table (map, kind, routes, zones, seconds) and, as the LAST line, one JSON object
`{"import_s": {MAP_NAME: seconds, ...}}` (null for a map that failed to import; the exit
status is then 1).

Target: under 2 s for each openDD roundabout (opendd/rdb1..rdb7).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pinning import pin  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_MAPS = REPO.parent / "shared/maps"

# Scene options a map needs (by path relative to the maps folder); every other map imports without.
# None: not timed (every junction of multi_intersections has traffic lights, which import-map refuses).
SCENE_OPTIONS: dict[str, dict | None] = {
    "opendrive/carla/Town03.xodr": {"junction": "200"},
    "opendrive/esmini/multi_intersections.xodr": None,
    "lanelet2/mapping_example.osm": {"junction": "c6", "origin": (49.0, 8.4)},  # c1 has traffic lights
}




def map_list(maps_dir: Path) -> list[tuple[str, Path, dict]]:
    """(name, path, options) of every map to import."""
    found: list[tuple[str, Path, dict]] = []
    if maps_dir.is_dir():
        for p in sorted(maps_dir.rglob("*")):
            if p.suffix not in (".xodr", ".osm"):
                continue
            rel = p.relative_to(maps_dir).as_posix()
            name = rel.removeprefix("opendrive/").rsplit(".", 1)[0]
            if SCENE_OPTIONS.get(rel, {}) is not None:
                found.append((name, p, SCENE_OPTIONS.get(rel, {})))
    for p in sorted((REPO / "maps").glob("*.xodr")):
        found.append((f"maps/{p.stem}", p, {}))
    return found


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--maps", type=Path, default=DEFAULT_MAPS, help=f"shared maps folder (default {DEFAULT_MAPS})")
    ap.add_argument("--repeat", type=int, default=3, help="timed imports per map after the warm-up (best counts)")
    args = ap.parse_args()
    note = pin("0")

    sys.path.insert(0, str(REPO))
    from coopcli.errors import CoopError
    from coopcli.map.importer import ImportOptions, import_map

    maps = map_list(args.maps)
    if not maps:
        print(f"no maps found in {args.maps} or {REPO / 'maps'}", file=sys.stderr)
        return 1
    print(f"import_map timings, best of {args.repeat} after one warm-up; {note}")
    width = max(len(n) for n, _, _ in maps)
    header = f"{'map':<{width}}  {'kind':<18} {'routes':>6} {'zones':>6} {'seconds':>8}"
    print(header)
    print("-" * len(header))
    results: dict[str, float | None] = {}
    for name, path, kw in maps:
        opts = ImportOptions(**kw)
        try:
            scenario = import_map(path, opts)  # warm-up
            best = float("inf")
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                import_map(path, opts)
                best = min(best, time.perf_counter() - t0)
        except CoopError as e:
            results[name] = None
            print(f"{name:<{width}}  FAILED: {e}")
            continue
        results[name] = round(best, 3)
        print(
            f"{name:<{width}}  {scenario.kind.value:<18} {len(scenario.routes):>6} "
            f"{len(scenario.conflict_zones):>6} {best:>8.3f}",
            flush=True,
        )
    slow = [n for n, s in results.items() if n.startswith("opendd/") and s is not None and s >= 2.0]
    print("-" * len(header))
    print("target: each openDD roundabout under 2 s:", "met" if not slow else f"MISSED by {', '.join(slow)}")
    print(json.dumps({"import_s": results}))
    return 1 if any(s is None for s in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
