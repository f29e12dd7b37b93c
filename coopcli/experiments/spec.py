"""The sweep spec: which runs a sweep holds, and their stable ids.

A `SweepSpec` comes from a TOML file (`examples/sweep.toml`) and/or command-line options; options
given on the command line override the file (`SweepSpec.from_sources`). `expand` turns it into
`RunKey`s (map, planner, cav_share, seed), each with a stable `run_id`: the SHA-256 of the key, the
map file's content hash and the simulation settings, so a rerun finds the runs it already did and a
changed map or setting makes new runs.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from coopcli.experiments.errors import SweepError

# Runs of one map a worker steps together by default (`runner.execute_batch`): the simulation loop's
# Python cost and the single-set predictions are paid once for all of them. The paper preset at scale
# 0.1 on 2 workers: 402.5 s at 8, 345.4 s at 16, 347.1 s at 32 (the same metrics); 16 keeps batches
# small enough to share the workers evenly and to lose little when a sweep is killed.
BATCH = 16

DEFAULT_PLANNERS = ("none", "nc", "fifo")
DEFAULT_CAV_SHARES = tuple(round(0.1 * i, 10) for i in range(11))  # 0 %, 10 %, ..., 100 % as in the paper
DEFAULT_SEEDS = tuple(range(5))
SHARE_DIGITS = 6  # CAV shares are rounded to this many digits (0.30000000000000004 -> 0.3)


@dataclass(frozen=True)
class SweepSpec:
    """Every run of a sweep: maps x planners x cav_shares x seeds with one simulation setting.

    maps: scenario map JSON paths. duration, dt, latency [s]; n_vehicles per scene. None: the
    simulator's default (`SimConfig`; the defaults live there only) and not part of the run id.
    sim: further keyword arguments for the simulator's `SimConfig` (the TOML `[simulation]` table;
    a nested table such as `[simulation.cav]` replaces fields of that sub-config).
    planner: fields of the planners' `PlannerConfig` (the TOML `[planner]` table: switching_cost,
    weight_time, candidate_cap, horizon, ...); they become `SimConfig.planner` and enter the run id.
    scenarios: explicit (map, seed) scenarios (the paper preset); when given they replace the
    maps x seeds product and `maps` must be exactly their maps.
    """

    maps: tuple[str, ...]
    planners: tuple[str, ...] = DEFAULT_PLANNERS
    cav_shares: tuple[float, ...] = DEFAULT_CAV_SHARES
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    duration: float | None = None
    dt: float | None = None
    latency: float | None = None
    n_vehicles: int | None = None
    sim: dict[str, Any] = field(default_factory=dict)
    planner: dict[str, Any] = field(default_factory=dict)
    scenarios: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(dict.fromkeys((str(m), int(s)) for m, s in self.scenarios)))
        if self.scenarios:
            object.__setattr__(self, "maps", tuple(dict.fromkeys(m for m, _ in self.scenarios)))
            object.__setattr__(self, "seeds", tuple(dict.fromkeys(s for _, s in self.scenarios)))
        object.__setattr__(self, "maps", tuple(str(m) for m in self.maps))
        object.__setattr__(self, "planners", tuple(dict.fromkeys(canonical_planner(p) for p in self.planners)))
        object.__setattr__(self, "cav_shares", tuple(dict.fromkeys(round(float(c), SHARE_DIGITS) for c in self.cav_shares)))
        object.__setattr__(self, "seeds", tuple(dict.fromkeys(int(s) for s in self.seeds)))
        if not self.maps:
            raise SweepError("no maps: give --map or `maps` in the config file")
        if not self.planners:
            raise SweepError("no planners")
        if not self.cav_shares or any(not 0.0 <= c <= 1.0 for c in self.cav_shares):
            raise SweepError(f"CAV shares must lie in [0, 1], got {list(self.cav_shares)}")
        if not self.seeds or any(s < 0 for s in self.seeds):
            raise SweepError(f"seeds must be non-negative integers, got {list(self.seeds)}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise SweepError(f"duration must be > 0 s, got {self.duration}")
        if self.dt is not None and not (math.isfinite(self.dt) and 0 < self.dt <= (self.duration or math.inf)):
            raise SweepError(f"dt must be in (0, duration], got {self.dt}")
        if self.latency is not None and not (math.isfinite(self.latency) and self.latency >= 0):
            raise SweepError(f"latency must be >= 0 s, got {self.latency}")
        if self.n_vehicles is not None and self.n_vehicles < 1:
            raise SweepError(f"n_vehicles must be >= 1, got {self.n_vehicles}")

    @property
    def n_runs(self) -> int:
        return len(self.scenario_list()) * len(self.planners) * len(self.cav_shares)

    def scenario_list(self) -> tuple[tuple[str, int], ...]:
        """Every (map, seed) scenario: the explicit list, or maps x seeds (maps outermost)."""
        return self.scenarios or tuple((m, s) for m in self.maps for s in self.seeds)

    def sim_options(self) -> dict[str, Any]:
        """The simulator settings every run of the sweep shares (they enter the run id)."""
        base = {"duration": self.duration, "dt": self.dt, "latency": self.latency, "n_vehicles": self.n_vehicles}
        out = {**{k: v for k, v in base.items() if v is not None}, **self.sim}
        if self.planner:  # left out when empty, so run ids of sweeps without [planner] stay the same
            out["planner"] = dict(sorted(self.planner.items()))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {f.name: ([list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}

    @classmethod
    def from_sources(cls, file_values: dict[str, Any] | None = None, **overrides: Any) -> SweepSpec:
        """A spec from config-file values, with every override that is not None taking precedence."""
        values = dict(file_values or {})
        values.update({k: v for k, v in overrides.items() if v is not None})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise SweepError(f"unknown sweep setting(s): {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        if "maps" not in values:
            raise SweepError("no maps: give --map or `maps` in the config file")
        return cls(**values)

    def with_maps(self, maps: tuple[str, ...]) -> SweepSpec:
        return replace(self, maps=maps)


def canonical_planner(name: str) -> str:
    """A planner name with its option flags sorted and once each ('opt+cut+complete' ->
    'opt+complete+cut'), so one variant has one run id and one row in the report."""
    base, *flags = str(name).strip().split("+")
    return "+".join([base, *sorted(set(f.strip() for f in flags))])


@dataclass(frozen=True, order=True)
class RunKey:
    """One run: a map (its file path), a planner, a CAV share and a seed."""

    map: str
    planner: str
    cav_share: float
    seed: int

    @property
    def map_name(self) -> str:
        return Path(self.map).stem


def file_sha256(path: str | Path) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as e:
        raise SweepError(f"cannot read map: {e.strerror or e}", path=str(path)) from None


def run_id(key: RunKey, map_sha: str, sim_options: dict[str, Any]) -> str:
    """Stable id of a run: hash of (map name + content, planner, share, seed, settings), 16 hex digits."""
    payload = {"map": key.map_name, "map_sha256": map_sha, "planner": key.planner,
               "cav_share": round(key.cav_share, SHARE_DIGITS), "seed": key.seed, "sim": sim_options}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(spec: SweepSpec) -> list[tuple[str, RunKey]]:
    """(run_id, key) of every run, maps outermost then seeds, CAV shares, planners (planners of one
    scenario stay adjacent, so a partial sweep holds complete planner comparisons)."""
    opts = spec.sim_options()
    shas = {m: file_sha256(m) for m in spec.maps}
    out = []
    for m, seed in spec.scenario_list():
        for share in spec.cav_shares:
            for planner in spec.planners:
                key = RunKey(m, planner, share, seed)
                out.append((run_id(key, shas[m], opts), key))
    ids = [i for i, _ in out]
    if len(set(ids)) != len(ids):
        raise SweepError("two runs of the sweep have the same id (the same map listed twice under different paths?)")
    return out


# ----------------------------------------------------------------------------- parsing


def parse_floats(text: str, name: str = "value") -> tuple[float, ...]:
    """'0.4' | '0,0.4,1' | 'START:STOP:STEP' (STOP included) -> floats."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            n = int(math.floor((parts[1] - parts[0]) / parts[2] + 1e-9))
            return tuple(round(parts[0] + i * parts[2], SHARE_DIGITS) for i in range(n + 1))
        return tuple(float(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise SweepError(f"{name}: expected a number, a list A,B,C or START:STOP:STEP, got '{text}'") from None


def parse_ints(text: str, name: str = "value") -> tuple[int, ...]:
    """'3' | '0-9' (both included) | '0,2,5' | '0-4,10' -> ints."""
    out: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise SweepError(f"{name}: the range {part} is reversed (write {hi}-{lo})")
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise SweepError(f"{name}: expected integers as N, A-B or A,B,C, got '{text}'") from None
    if not out:
        raise SweepError(f"{name}: no values in '{text}'")
    return tuple(out)


def expand_map_globs(patterns: list[str], base: Path | None = None) -> tuple[str, ...]:
    """Map paths from paths and glob patterns (sorted matches; a pattern matching nothing is an error).
    Relative entries are taken relative to `base` (the config file's folder) when given."""
    out: list[str] = []
    for pat in patterns:
        p = Path(pat)
        if base is not None and not p.is_absolute():
            p = base / p
        if any(ch in pat for ch in "*?["):
            hits = sorted(glob.glob(str(p)))
            if not hits:
                raise SweepError(f"no map matches '{pat}'")
            out.extend(hits)
        else:
            if not p.is_file():
                raise SweepError("map not found", path=str(p))
            out.append(str(p))
    return tuple(dict.fromkeys(out))


def config_fields(which: str) -> dict[str, Any]:
    """name -> default of `SimConfig` ('simulation') or `PlannerConfig` ('planner')."""
    import dataclasses

    from coopcli.planning.problem import PlannerConfig
    from coopcli.simulation.config import SimConfig

    out = {}
    for f in dataclasses.fields(PlannerConfig if which == "planner" else SimConfig):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
        else:
            out[f.name] = None
    return out


def check_config_keys(table: dict[str, Any], which: str, prefix: str = "") -> None:
    """One clear line for a key `SimConfig` / `PlannerConfig` (or a nested sub-config) lacks."""
    import dataclasses

    known = config_fields(which)
    name = prefix or which
    for k, v in table.items():
        if k not in known:
            raise SweepError(f"unknown [{name}] key '{k}' (known: {', '.join(sorted(known))})")
        if isinstance(v, dict):
            sub = known[k]
            if not dataclasses.is_dataclass(sub):
                raise SweepError(f"[{name}.{k}] is a table but '{k}' is a single value")
            have = {f.name for f in dataclasses.fields(sub)}
            bad = sorted(set(v) - have)
            if bad:
                raise SweepError(f"unknown [{name}.{k}] key '{bad[0]}' (known: {', '.join(sorted(have))})")


def load_spec_file(path: Path) -> dict[str, Any]:
    """Values of a sweep TOML file (see examples/sweep.toml); map paths relative to the current folder.

    Keys: maps (list of paths/globs), planners (list), cav_shares (list or "START:STOP:STEP"),
    seeds (list or "A-B"), duration, dt, latency, n_vehicles, a [simulation] table (alias [sim]) of
    `SimConfig` fields and a [planner] table of `PlannerConfig` fields. A key neither config has fails.
    """
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError("config file not found", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SweepError(f"cannot read: {e}", path=str(path)) from None
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"not TOML: {e}", path=str(path)) from None
    d = d.get("sweep", d)
    out: dict[str, Any] = {}
    try:
        for k, v in d.items():
            if k == "maps":
                out[k] = expand_map_globs([v] if isinstance(v, str) else list(v))
            elif k == "planners":
                out[k] = tuple(v.split(",")) if isinstance(v, str) else tuple(v)
            elif k == "cav_shares":
                out[k] = parse_floats(v, k) if isinstance(v, str) else tuple(float(x) for x in (v if isinstance(v, list) else [v]))
            elif k == "seeds":
                out[k] = parse_ints(v, k) if isinstance(v, str) else tuple(int(x) for x in (v if isinstance(v, list) else [v]))
            elif k in ("duration", "dt", "latency"):
                out[k] = float(v)
            elif k == "n_vehicles":
                out[k] = int(v)
            elif k in ("sim", "simulation"):
                if not isinstance(v, dict):
                    raise SweepError(f"[{k}] must be a table", path=str(path))
                if "planner" in v:
                    raise SweepError(f"put planner settings in a [planner] table, not [{k}.planner]", path=str(path))
                check_config_keys(v, "simulation")
                out["sim"] = {**out.get("sim", {}), **v}
            elif k == "planner":
                if not isinstance(v, dict):
                    raise SweepError("[planner] must be a table", path=str(path))
                check_config_keys(v, "planner")
                out[k] = dict(v)
            else:
                raise SweepError(f"unknown key '{k}'", path=str(path))
    except SweepError as e:
        if e.path is None:
            e = SweepError(e.message, path=str(path))
        raise e from None
    except (TypeError, ValueError) as e:
        raise SweepError(f"bad value: {e}", path=str(path)) from None
    return out
