"""The settings of a run: what a sweep shares besides map, planner, CAV share and seed.

A run's settings are its simulator options (`SweepSpec.sim_options()`: duration, dt, latency,
n_vehicles, the [simulation] and [planner] tables, --realtime, --models), stored in the
row's meta as `sim_options`. Runs of different settings are different experiments: the report
never pools them (`coop report` writes one report per settings). The simulator (native | sumo) is
left out: native and SUMO runs of one setting are compared side by side by design (docs/sumo.md).
"""

from __future__ import annotations

import json
from typing import Any

SIDE_BY_SIDE = ("simulator",)  # options whose values the report sets side by side instead of apart
DEFAULT = "default"  # label of an option a settings group leaves at the simulator's default


def settings_key(sim_options: dict[str, Any]) -> str:
    """Canonical JSON of the settings in `sim_options` (the side-by-side options left out)."""
    kept = {k: v for k, v in sim_options.items() if k not in SIDE_BY_SIDE}
    return json.dumps(kept, sort_keys=True, separators=(",", ":"), default=str)


def settings_of_meta(meta: Any) -> str:
    """`settings_key` of a store row's meta (JSON text or dict); {} when it has none (a row of an old store)."""
    try:
        d = json.loads(meta) if isinstance(meta, str) else (meta or {})
    except ValueError:
        d = {}
    opts = d.get("sim_options") if isinstance(d, dict) else None
    return settings_key(opts if isinstance(opts, dict) else {})


def _flat(key: str) -> dict[str, Any]:
    """settings key -> {'duration': 5.0, 'planner.switching_cost': 0.0, ...} (a model folder by its path;
    a table inside a sub-config's field, e.g. a drawn HDV parameter, as one value '{hi=5, lo=5, ...}')."""
    out: dict[str, Any] = {}

    def walk(prefix: str, v: Any, depth: int) -> None:
        if isinstance(v, dict) and set(v) == {"path", "sha256"}:
            out[prefix] = f"{v['path']} (sha256 {str(v['sha256'])[:8]})"
        elif isinstance(v, dict) and depth < 2:
            for k in sorted(v):
                walk(f"{prefix}.{k}" if prefix else k, v[k], depth + 1)
        elif isinstance(v, dict):
            out[prefix] = "{" + ", ".join(f"{k}={_value(v[k])}" for k in sorted(v)) + "}"
        else:
            out[prefix] = v

    walk("", json.loads(key), 0)
    return out


def describe_settings(keys: list[str]) -> dict[str, str]:
    """A short label per settings key: only the options in which the keys differ, 'duration=5,
    latency=0.3' ('duration=default' for an option a key leaves out); 'same settings' for one key."""
    flats = {k: _flat(k) for k in keys}
    names = sorted({n for f in flats.values() for n in f})
    differ = [n for n in names if len({json.dumps(f.get(n), default=str) for f in flats.values()}) > 1]
    if not differ:
        return {k: "same settings" for k in keys}
    return {k: ", ".join(f"{n}={_value(f[n]) if n in f else DEFAULT}" for n in differ) for k, f in flats.items()}


def _value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v).lower() if isinstance(v, bool) else str(v)
