"""Running a sweep: every run of a `SweepSpec` not yet ok in the store, in parallel, with progress.

One code path for every backend: joblib's `Parallel` under `parallel_config(backend=...)` with
loky (this machine, default all cores), dask (`dask.distributed`, `--address tcp://...` or a local
cluster) or ray (`ray.util.joblib`, `--address` of a ray cluster or a local one). Workers get a
small `RunTask` (the map *path*, not the map) and reload the map themselves (cached per worker
process), run the simulator and compute `RunMetrics`; only the row of metrics travels back.

The parent writes each row to the store as it arrives, so a sweep killed midway keeps every
finished run and a rerun does only the rest. A run that raises is recorded with status 'error'
and its error text; the sweep goes on (and a rerun tries it again).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import socket
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from coopcli.experiments.errors import BackendUnavailableError, SimulatorUnavailableError, SweepError
from coopcli.experiments.spec import RunKey, SweepSpec, expand
from coopcli.experiments.store import ResultsStore
from coopcli.map.scenario import ScenarioMap
from coopcli.map.scenario_io import load_scenario
from coopcli.metrics import run_metrics
from coopcli.simulation.run import SimRun

BACKENDS = ("loky", "dask", "ray")
CLUSTER_HINT = "pip install 'coopcli[cluster]'"

# run_fn(scenario, planner, cav_share, seed, options) -> SimRun; options: SweepSpec.sim_options() + exec options
RunFn = Callable[[ScenarioMap, str, float, int, dict], SimRun]


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run. exec_options (realtime, log_plans, ...) do not enter the run id."""

    run_id: str
    key: RunKey
    sim_options: dict[str, Any]
    exec_options: dict[str, Any] = field(default_factory=dict)
    run_fn: RunFn | None = None  # None: the simulator (`simulate_with_options`)
    save_tracks: str | None = None  # folder for the run files (see save_run_files)


RunResult = dict[str, Any]  # one store row


@dataclass(frozen=True)
class SweepSummary:
    total: int  # runs in the spec
    skipped: int  # already ok in the store
    ok: int  # done ok now
    error: int  # done with an error now
    elapsed_s: float

    @property
    def ran(self) -> int:
        return self.ok + self.error


# ----------------------------------------------------------------------------- the simulator


SIMULATOR_MODULES = ("coopcli.simulation.simulator", "coopcli.simulation.simulate")  # where simulate_run may live


def load_simulator() -> tuple[Callable[..., SimRun], type] | None:
    """(simulate_run, SimConfig) of the installed simulator, or None when it is missing."""
    import importlib

    for name in SIMULATOR_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name and name.startswith(e.name):
                continue
            raise
        fn = getattr(mod, "simulate_run", None)
        cfg = getattr(mod, "SimConfig", None)
        if cfg is None:
            cfg = getattr(importlib.import_module("coopcli.simulation.config"), "SimConfig", None)
        if fn is not None and cfg is not None:
            return fn, cfg
    return None


def simulator_available() -> bool:
    return load_simulator() is not None


def require_simulator() -> tuple[Callable[..., SimRun], type]:
    sim = load_simulator()
    if sim is None:
        raise SimulatorUnavailableError(
            "the simulator (coopcli.simulation.simulator: simulate_run) is not part of this install yet; "
            "`coop simulate` needs it"
        )
    return sim


def simulate_with_options(scenario: ScenarioMap, planner: str, cav_share: float, seed: int, options: dict) -> SimRun:
    """The default run function: `simulate_run` with a `SimConfig` built from the sweep's options.

    options["log_plans"]: a file for the planner's per-cycle records (JSON lines, written at the end).
    """
    simulate_run, sim_config = require_simulator()
    options = dict(options)
    log_path = options.pop("log_plans", None)
    simulator = options.pop("simulator", "native")
    map_path = options.pop("map_path", None)
    pred = options.pop(PREDICTION_MODELS, None)
    config = build_sim_config(sim_config, options)
    if pred is not None:
        config = dataclasses.replace(config, prediction_driver=prediction_driver(pred))
    if simulator == "sumo":  # SUMO co-simulation (optional extra): same SimRun, meta["simulator"] == "sumo"
        from coopcli.simulation.sumo import simulate_run_sumo

        simulate_run = functools.partial(simulate_run_sumo, map_path=Path(map_path) if map_path else None)
    if not log_path:
        return simulate_run(scenario, planner, cav_share, seed, config)
    from coopcli.fileio import atomic_write_text

    records: list[dict] = []
    run = simulate_run(scenario, planner, cav_share, seed, config, on_cycle=records.append)
    atomic_write_text(Path(log_path), "".join(json.dumps(_jsonable(r), sort_keys=True) + "\n" for r in records))
    return run


def check_sim_config(options: dict) -> None:
    """Fail up front (not once per run) when the simulator is missing or rejects the settings."""
    _, sim_config = require_simulator()
    check_simulator(options.get("simulator", "native"))
    if PREDICTION_MODELS in options:
        prediction_driver(options[PREDICTION_MODELS])
    options = {k: v for k, v in options.items() if k not in ("log_plans", "simulator", PREDICTION_MODELS)}
    try:
        build_sim_config(sim_config, options)
    except (TypeError, ValueError) as e:
        raise SweepError(f"bad simulation settings: {e}") from None


def check_sumo_maps(maps) -> None:
    """Every map has a SUMO net that passes the route-mapping check, or the sweep fails up front."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.sumo.network import SumoMapError, scene_net

    for path in maps:
        try:
            scene_net(load_scenario(Path(path)), Path(path))
        except SumoMapError as e:
            raise SweepError(f"--simulator sumo cannot run {path}: {e}") from None


SIMULATORS = ("native", "sumo")
PREDICTION_MODELS = "prediction_models"  # sim option: {"path", "sha256"} of a gap/ + acc/ folder


def _models_sha256(model_dir: Path) -> str:
    h = hashlib.sha256()
    for sub in ("gap", "acc"):
        for name in ("model.json", "model.safetensors"):
            p = model_dir / sub / name
            try:
                data = p.read_bytes()
            except OSError as e:
                raise SweepError(f"cannot read prediction model: {e.strerror or e}", path=str(p)) from None
            h.update(f"{sub}/{name}:{len(data)}:".encode())
            h.update(data)
    return h.hexdigest()


def prediction_models_setting(model_dir: str | Path) -> dict[str, str]:
    """The sim option of `coop simulate --prediction-models DIR` (DIR holds gap/ and acc/): the
    absolute folder and the SHA-256 of its model files. Both enter the run id, so other weights
    make other runs; the models are loaded once here, so a bad folder fails the sweep up front."""
    d = Path(model_dir).resolve()
    setting = {"path": str(d), "sha256": _models_sha256(d)}
    prediction_driver(setting)
    return setting


def prediction_driver(setting: Any):
    """The planner's prediction driver (MLP_acc + MLP_gap) of a `prediction_models_setting`."""
    if not (isinstance(setting, dict) and set(setting) == {"path", "sha256"}):
        raise SweepError("prediction_models must come from `coop simulate --prediction-models DIR`")
    return _load_prediction_driver(str(setting["path"]), str(setting["sha256"]))


@functools.lru_cache(maxsize=4)
def _load_prediction_driver(path: str, sha256: str):
    from coopcli.models.model_files import load_model
    from coopcli.models.protocol import Driver

    if _models_sha256(Path(path)) != sha256:
        raise SweepError("the prediction models changed since the sweep was set up", path=path)
    gap, acc = load_model(Path(path) / "gap"), load_model(Path(path) / "acc")
    if gap.kind != "gap" or acc.kind != "acc":
        raise SweepError("--prediction-models: gap/ must hold an MLP_gap and acc/ an MLP_acc", path=path)
    return Driver(acc.model, gap.model)


def check_simulator(name: str) -> None:
    """An unknown simulator, or SUMO when it is not installed, fails the sweep up front."""
    if name not in SIMULATORS:
        raise SweepError(f"unknown simulator '{name}' (one of {', '.join(SIMULATORS)})")
    if name == "sumo":
        from coopcli.simulation.sumo import INSTALL_HINT, sumo_available

        if not sumo_available():
            raise SimulatorUnavailableError(f"--simulator sumo needs SUMO: {INSTALL_HINT}")


def build_sim_config(config_cls: type, options: dict) -> Any:
    """`config_cls(**options)` for the options it has; an option it lacks is an error unless its value
    is the neutral default (latency 0, realtime off, no plan log), so older simulators still run.

    options["planner"] (a dict) becomes the `planner` field: the default `PlannerConfig` with those
    fields replaced; any other dict value replaces fields of that sub-config (`cav`, `hdv`).
    """
    import dataclasses

    from coopcli.experiments.spec import PENDING_PLANNER_KEYS

    defaults = {f.name: f.default for f in dataclasses.fields(config_cls)}
    neutral = {"latency": 0.0, "realtime": False}
    kwargs, missing = {}, []
    for k, v in options.items():
        if k in defaults:
            if isinstance(v, dict):
                sub = defaults[k]
                if not dataclasses.is_dataclass(sub):
                    raise SweepError(f"SimConfig.{k} is not a table of settings")
                have = {f.name for f in dataclasses.fields(sub)}
                v = dict(v)
                for pk, neutral_value in (PENDING_PLANNER_KEYS.items() if k == "planner" else ()):
                    if pk in v and pk not in have:
                        if v.pop(pk) != neutral_value:
                            raise SweepError(f"PlannerConfig has no '{pk}' yet: only {pk} = {neutral_value} runs")
                unknown = sorted(set(v) - have)
                if unknown:
                    raise SweepError(f"unknown {k} setting(s) {', '.join(unknown)} (known: {', '.join(sorted(have))})")
                v = dataclasses.replace(sub, **v)
            kwargs[k] = v
        elif not (k in neutral and v == neutral[k]):
            missing.append(k)
    if missing:
        raise SweepError(f"the simulator's SimConfig has no setting(s) {', '.join(missing)}")
    return config_cls(**kwargs)


# ----------------------------------------------------------------------------- one run (in a worker)


@functools.lru_cache(maxsize=16)
def _cached_map(path: str, mtime_ns: int) -> ScenarioMap:
    return load_scenario(Path(path))


def load_map_cached(path: str) -> ScenarioMap:
    """A scenario map, loaded once per worker process (reloaded when the file changes)."""
    return _cached_map(str(path), os.stat(path).st_mtime_ns)


def execute_run(task: RunTask) -> RunResult:
    """Run one task and return its store row; an exception becomes an 'error' row (never raised)."""
    k = task.key
    row: RunResult = {"run_id": task.run_id, "map": k.map_name, "map_path": k.map, "planner": k.planner,
                      "cav_share": k.cav_share, "seed": k.seed}
    meta: dict[str, Any] = {"sim_options": task.sim_options, "host": socket.gethostname(), "pid": os.getpid()}
    t0 = time.perf_counter()
    try:
        scenario = load_map_cached(k.map)
        row["scene_kind"] = scenario.kind.value
        fn = task.run_fn or simulate_with_options
        options = {**task.sim_options, **task.exec_options}
        if options.get("simulator") == "sumo":
            options["map_path"] = k.map  # the co-simulation converts the OpenDRIVE file next to the JSON
        run = fn(scenario, k.planner, k.cav_share, k.seed, options)
        metrics = run_metrics(run, scenario)
        if task.save_tracks:
            save_run_files(run, Path(task.save_tracks), task.run_id)
        row.update(metrics.as_dict())
        row["status"] = "ok"
        meta["run"] = _jsonable(run.meta)
    except Exception as e:  # noqa: BLE001 - recorded, the sweep goes on
        row["status"] = "error"
        row["error"] = f"{type(e).__name__}: {e}"
        meta["traceback"] = traceback.format_exc(limit=8)
    row["elapsed_s"] = time.perf_counter() - t0
    row["meta"] = meta
    return row


def save_tracks(run: SimRun, path: Path) -> None:
    """The SimRun's arrays as one .npz (meta as a JSON string), written atomically."""
    import dataclasses

    from coopcli.fileio import atomic_write

    arrays = {f.name: np.asarray(getattr(run, f.name)) for f in dataclasses.fields(run) if f.name != "meta"}
    arrays["coll_kind"] = np.asarray([getattr(c, "value", c) for c in arrays["coll_kind"]], dtype=str)
    arrays["meta"] = np.asarray(json.dumps(_jsonable(run.meta), sort_keys=True))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    atomic_write(path, write)


def save_run_files(run: SimRun, folder: Path, run_id: str) -> None:
    """`--save-tracks`: <run_id>.npz (the whole SimRun, for `coop render`), <run_id>.parquet (canonical
    tracks, FORMATS.md) and <run_id>_ind/ (the same tracks in the inD layout, 1/dt frames per second),
    so other tools and `coop import-dataset` read them."""
    from coopcli.datasets.writers import write_ind
    from coopcli.fileio import atomic_write
    from coopcli.simulation.io import tracks_table

    save_tracks(run, folder / f"{run_id}.npz")
    tracks = tracks_table(run)
    atomic_write(folder / f"{run_id}.parquet", lambda tmp: tracks.to_parquet(tmp, index=False))
    dt = float(run.meta.get("dt") or np.median(np.diff(run.t)))
    ind = tracks.assign(t=np.round(tracks["t"] - run.t[0], 6))
    ind["recording_id"] = pd.Series("00", index=ind.index, dtype=tracks["recording_id"].dtype)
    write_ind(ind, folder / f"{run_id}_ind", 0, frame_rate=round(1.0 / dt, 6))


def _jsonable(d: Any) -> Any:
    return json.loads(json.dumps(d, default=lambda o: getattr(o, "value", None) or str(o)))


# ----------------------------------------------------------------------------- the sweep (in the parent)


def run_sweep(
    spec: SweepSpec,
    store_path: Path,
    *,
    jobs: int | None = None,
    backend: str = "loky",
    address: str | None = None,
    run_fn: RunFn | None = None,
    exec_options: dict[str, Any] | None = None,
    save_tracks_dir: Path | None = None,
    progress: bool = True,
    on_result: Callable[[RunResult], None] | None = None,
) -> SweepSummary:
    """Run every run of `spec` that is not yet ok in the store at `store_path`; return counts.

    jobs: parallel workers (None or -1: all cores). backend: loky | dask | ray (address: the
    scheduler / cluster to join; without it a local one). run_fn replaces the simulator (tests).
    """
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend '{backend}' (one of {', '.join(BACKENDS)})")
    if jobs is not None and jobs == 0:
        raise SweepError("--jobs must be a positive number or -1 (all cores)")
    if run_fn is None:
        check_sim_config({**spec.sim_options(), **(exec_options or {})})
        if spec.sim_options().get("simulator") == "sumo":
            check_sumo_maps(spec.maps)
    t0 = time.perf_counter()
    runs = expand(spec)
    with ResultsStore(store_path) as store:
        store.set_info("last_spec", json.dumps(spec.to_dict(), sort_keys=True, default=str))
        done = store.ok_ids()
        todo = [(rid, key) for rid, key in runs if rid not in done]
        tasks = [RunTask(rid, key, spec.sim_options(), _task_exec_options(exec_options, rid, len(runs)), run_fn,
                         str(save_tracks_dir) if save_tracks_dir else None) for rid, key in todo]
        n_ok = n_err = 0
        with _progress(len(tasks), len(runs) - len(tasks), enabled=progress) as advance:
            for row in _parallel_map(tasks, jobs=jobs, backend=backend, address=address):
                store.record(row)
                if row["status"] == "ok":
                    n_ok += 1
                else:
                    n_err += 1
                advance(row)
                if on_result is not None:
                    on_result(row)
    return SweepSummary(len(runs), len(runs) - len(tasks), n_ok, n_err, time.perf_counter() - t0)


def _task_exec_options(exec_options: dict[str, Any] | None, rid: str, n_runs: int) -> dict[str, Any]:
    """Exec options of one run: a plan log FILE becomes FILE.<run id> when the sweep has several runs."""
    opts = dict(exec_options or {})
    if opts.get("log_plans") and n_runs > 1:
        p = Path(opts["log_plans"])
        opts["log_plans"] = str(p.with_name(f"{p.stem}.{rid}{p.suffix}"))
    return opts


def _parallel_map(tasks: list[RunTask], *, jobs: int | None, backend: str, address: str | None) -> Iterator[RunResult]:
    """Rows of `execute_run` over `tasks` as they finish, through joblib on the chosen backend."""
    if not tasks:
        return
    from joblib import Parallel, delayed, parallel_config

    n_jobs = -1 if jobs is None else jobs
    with _backend(backend, address, n_jobs) as name:
        with parallel_config(backend=name, n_jobs=n_jobs):
            par = Parallel(return_as="generator_unordered" if name == "loky" else "generator", batch_size=1,
                           pre_dispatch="2*n_jobs")
            try:
                yield from par(delayed(execute_run)(t) for t in tasks)
            except KeyboardInterrupt:
                raise
            except Exception as e:  # a worker that died (segfault, os._exit, lost cluster node)
                if type(e).__name__ in ("TerminatedWorkerError", "BrokenProcessPool", "CommClosedError", "RayActorError"):
                    raise SweepError(f"a worker died ({type(e).__name__}); finished runs are stored, rerun to resume") from e
                raise


@contextlib.contextmanager
def _backend(backend: str, address: str | None, n_jobs: int) -> Iterator[str]:
    """Set up the joblib backend (dask client / ray connection) and yield its joblib name."""
    if backend == "loky":
        if address:
            raise SweepError("--address needs --backend dask or ray")
        yield "loky"
        return
    if backend == "dask":
        try:
            import distributed  # noqa: F401 (registers joblib's dask backend)
            from distributed import Client
        except ImportError:
            raise BackendUnavailableError(f"the dask backend needs dask.distributed: {CLUSTER_HINT}") from None
        try:
            client = Client(address) if address else Client(n_workers=os.cpu_count() if n_jobs < 0 else n_jobs,
                                                           threads_per_worker=1, processes=True)
        except OSError as e:
            raise BackendUnavailableError(f"cannot reach the dask scheduler at {address}: {e}") from None
        try:
            yield "dask"
        finally:
            client.close()
        return
    try:
        import ray
        from ray.util.joblib import register_ray
    except ImportError:
        raise BackendUnavailableError(f"the ray backend needs ray: {CLUSTER_HINT}") from None
    register_ray()
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address) if address else ray.init(num_cpus=None if n_jobs < 0 else n_jobs)
        except ConnectionError as e:
            raise BackendUnavailableError(f"cannot reach the ray cluster at {address}: {e}") from None
    try:
        yield "ray"
    finally:
        if started:
            ray.shutdown()


@contextlib.contextmanager
def _progress(n_todo: int, n_skipped: int, *, enabled: bool) -> Iterator[Callable[[RunResult], None]]:
    """A rich progress bar (runs done / to do, errors, elapsed, ETA) on stderr; `advance(row)` per result."""
    if not enabled:
        yield lambda row: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    errors = 0
    with Progress(TextColumn("[bold]simulate[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[note]}"),
                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True)) as bar:
        note = f"({n_skipped} already done)" if n_skipped else ""
        task = bar.add_task("runs", total=n_todo, note=note)

        def advance(row: RunResult) -> None:
            nonlocal errors
            errors += row["status"] != "ok"
            bar.update(task, advance=1, note=" ".join(x for x in (note, f"[red]{errors} failed[/]" if errors else "") if x))

        yield advance
