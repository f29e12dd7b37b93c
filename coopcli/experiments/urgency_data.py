"""Training data for MLP_urg and its fit (DESIGN.md: urgency training data).

Generation (`generate_urgency_data`), per run:
* a random shipped scene (one of the given maps, drawn with the run's seed) with `n_vehicles`
  = 10 vehicles, all CAVs, advanced `duration` seconds by the simulator under FIFO (the paper
  does not say which planner drives the data runs; FIFO is the cheapest one that coordinates, so
  the scenes look like cooperative traffic rather than a free-for-all);
* every planner cycle (0.2 s) of the run: the scene at that step (the simulator's records; t_slow
  rebuilt from the speeds), one conflicting CAV pair (i, j) drawn uniformly, both {<i, j>} and
  {<j, i>} predicted over `horizon` = 10 s in ONE `predict` call (B = 2; no previous set, the
  pair applies from t = 0; prediction model: the planner's default IDM + rule gap acceptance);
* label u_i - u_j = -L(ij) + L(ji), L the weighted time loss of `prediction.cost` (no switching
  cost), stored with the features (`urgency_features`) of i and j and both feasibility flags.
One Parquet part per run (`<out>/part-<run>.parquet`, written atomically): a rerun skips the
parts already there (resumable); runs go in parallel with joblib. `pandas.read_parquet(out)`
reads the whole set.

Fit: `coopcli.training.urgency.train_urgency` (the one supervised loop of `coopcli.training`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.errors import CoopError
from coopcli.fileio import atomic_write
from coopcli.map.scenario import ScenarioMap
from coopcli.map.scenario_io import load_scenario
from coopcli.models.protocol import DriverModel
from coopcli.planning.constraints import conflicting_cavs, nc_lists
from coopcli.planning.problem import default_prediction_driver
from coopcli.planning.urgency import FEATURE_NAMES, urgency_features
from coopcli.prediction.rollout import predict
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SLOW_SPEED, SceneState
from coopcli.simulation.config import SimConfig
from coopcli.simulation.run import SimRun
from coopcli.simulation.simulate import scene_index, simulate_run

PART = "part-{:05d}.parquet"
COLUMNS = ("run", "map", "t", "i", "j", *(f"{f}_i" for f in FEATURE_NAMES), *(f"{f}_j" for f in FEATURE_NAMES),
           "loss_ij", "loss_ji", "label", "feasible_ij", "feasible_ji")


class UrgencyDataError(CoopError):
    """Urgency data that cannot be generated or fitted (no maps, no usable rows)."""


@dataclass(frozen=True)
class UrgencyDataConfig:
    """runs and duration [s]: small defaults (paper: 2000 x 120 s); n_vehicles all CAVs; horizon,
    dt [s] of the label predictions; seed of the map draw, the traffic and the pair draws."""

    runs: int = 8
    duration: float = 30.0
    n_vehicles: int = 10
    horizon: float = 10.0
    dt: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.runs < 1 or self.n_vehicles < 2 or not (self.duration > 0 and 0 < self.dt <= self.horizon):
            raise ValueError("runs >= 1, n_vehicles >= 2, duration > 0 and 0 < dt <= horizon needed")


def pair_labels(idx: SceneIndex, st: SceneState, i: int, j: int, driver: DriverModel,
                horizon: float = 10.0, dt: float = 0.2) -> dict:
    """Predict {<i, j>} and {<j, i>} in one call (B = 2): loss_ij, loss_ji [s], the label
    u_i - u_j = loss_ji - loss_ij and both feasibility flags."""
    n = st.n
    cand = np.zeros((2, n, n), dtype=bool)
    cand[0, i, j] = True
    cand[1, j, i] = True
    pred = predict(idx, st, cand, driver, horizon=horizon, dt=dt, keep_previous_for=0.0)
    loss = pred.time_loss
    return {"loss_ij": float(loss[0]), "loss_ji": float(loss[1]), "label": float(loss[1] - loss[0]),
            "feasible_ij": bool(pred.feasible[0]), "feasible_ji": bool(pred.feasible[1])}


def run_seed(cfg: UrgencyDataConfig, run: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(cfg.seed), int(run), 0x0126])


def urgency_run(maps: Sequence[Path], run: int, cfg: UrgencyDataConfig,
                driver: DriverModel | None = None) -> pd.DataFrame:
    """The rows of one run (see the module docstring)."""
    rng = np.random.default_rng(run_seed(cfg, run))
    path = Path(sorted(str(m) for m in maps)[int(rng.integers(len(maps)))])
    m = _load(str(path))
    sim_seed = int(rng.integers(2**31 - 1))
    sim_cfg = SimConfig(duration=cfg.duration, n_vehicles=cfg.n_vehicles)
    res = simulate_run(m, "fifo", 1.0, sim_seed, sim_cfg)
    drv = driver if driver is not None else default_prediction_driver()
    idx = scene_index(m)
    period = int(round(sim_cfg.planner_period / sim_cfg.dt))
    rows = []
    for k, st in run_states(res, idx, period):
        st = replace(st, nc=nc_lists(idx, st))
        iu, ju = np.nonzero(np.triu(conflicting_cavs(idx, st), 1))
        if len(iu) == 0:
            continue
        p = int(rng.integers(len(iu)))
        i, j = int(iu[p]), int(ju[p])
        x = urgency_features(idx, st)
        lab = pair_labels(idx, st, i, j, drv, cfg.horizon, cfg.dt)
        row = {"run": run, "map": m.name, "t": float(res.t[k]), "i": i, "j": j}
        row.update({f"{f}_i": float(x[i, c]) for c, f in enumerate(FEATURE_NAMES)})
        row.update({f"{f}_j": float(x[j, c]) for c, f in enumerate(FEATURE_NAMES)})
        row.update(lab)
        rows.append(row)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def run_states(res: SimRun, idx: SceneIndex, every: int = 2) -> Iterator[tuple[int, SceneState]]:
    """(step, scene) every `every` steps of a simulated run, as the planner saw it: invalid slots
    masked, t_slow rebuilt from the recorded speeds (reset at a new trip), CAVs with their own
    route, HDVs with every route of their entry as candidates, empty NC lists."""
    n = res.route.shape[1]
    dt = float(res.t[1] - res.t[0]) if len(res.t) > 1 else 0.0
    t_slow = np.zeros(n)
    same_entry = idx.entry[:, None] == idx.entry[None, :]
    for k in range(len(res.t) - 1):
        if k:
            same = res.trip[k] == res.trip[k - 1]
            t_slow = np.where(same & (res.v[k] < SLOW_SPEED), t_slow + dt, 0.0)
        if k % every:
            continue
        valid = res.trip[k] >= 0
        route = np.where(valid, res.route[k], 0)
        cav = res.slot_is_cav & valid
        cand = np.where(cav[:, None], np.eye(idx.n_routes, dtype=bool)[route], same_entry[route])
        yield k, SceneState(route=route, s=np.where(valid, res.s[k], 0.0), v=np.where(valid, res.v[k], 0.0),
                            a=np.where(valid, res.a[k], 0.0), length=res.length, width=res.width, is_cav=cav,
                            t_slow=np.where(valid, t_slow, 0.0), candidate_routes=cand,
                            nc=np.zeros((n, n), dtype=bool), valid=valid)


@functools.lru_cache(maxsize=16)
def _load(path: str) -> ScenarioMap:
    return load_scenario(Path(path))


def _write_run(maps: tuple[str, ...], run: int, cfg: UrgencyDataConfig, out_dir: str) -> int:
    df = urgency_run([Path(m) for m in maps], run, cfg)
    atomic_write(Path(out_dir) / PART.format(run), lambda tmp: df.to_parquet(tmp, index=False))
    return len(df)


def generate_urgency_data(maps: Sequence[Path], out_dir: Path, cfg: UrgencyDataConfig = UrgencyDataConfig(),
                          jobs: int = 1, on_run: Callable[[int, int], None] | None = None) -> dict:
    """Write one part per run into out_dir, skipping parts already there. on_run(done, total).
    Returns {"runs": total, "skipped": already there, "rows": rows written now}."""
    from joblib import Parallel, delayed

    if not maps:
        raise UrgencyDataError("no map files")
    # absolute: joblib's reused worker processes keep the folder they were started in
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    todo = [r for r in range(cfg.runs) if not (out_dir / PART.format(r)).is_file()]
    keys = tuple(sorted(str(Path(m)) for m in maps))
    done, rows = 0, 0
    if on_run is not None:
        on_run(cfg.runs - len(todo), cfg.runs)
    par = Parallel(n_jobs=jobs, return_as="generator_unordered") if jobs != 1 else None
    work = (delayed(_write_run)(keys, r, cfg, str(out_dir)) for r in todo)
    results = par(work) if par is not None else (f(*a, **kw) for f, a, kw in work)
    for n_rows in results:
        done += 1
        rows += n_rows
        if on_run is not None:
            on_run(cfg.runs - len(todo) + done, cfg.runs)
    return {"runs": cfg.runs, "skipped": cfg.runs - len(todo), "rows": rows}


def read_urgency_data(paths: Sequence[Path]) -> pd.DataFrame:
    """Concatenate urgency data folders (or single part files)."""
    frames = []
    for p in paths:
        p = Path(p)
        files = sorted(p.glob("part-*.parquet")) if p.is_dir() else [p]
        if not files or not all(f.is_file() for f in files):
            raise UrgencyDataError("no urgency data parts (expected `coop generate-urgency-data` output)", path=str(p))
        parts = []
        for f in files:
            try:
                part = pd.read_parquet(f)
            except Exception as e:  # pyarrow raises several types for a bad file
                raise UrgencyDataError(f"cannot read Parquet: {' '.join(str(e).split())}", path=str(f)) from None
            missing = set(COLUMNS) - set(part.columns)
            if missing:
                raise UrgencyDataError(f"urgency data lacks columns {sorted(missing)}", path=str(f))
            parts.append(part)
        if sum(map(len, parts)) == 0:
            raise UrgencyDataError(f"the urgency data has no rows ({len(parts)} empty parts)", path=str(p))
        frames += parts
    return pd.concat(frames, ignore_index=True)
