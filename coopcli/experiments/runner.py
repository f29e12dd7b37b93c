"""Running a sweep: every run of a `SweepSpec` not yet ok in the store, in parallel, with progress.

Three backends: joblib's loky (this machine, default all cores), dask futures (`dask.distributed`,
`--address tcp://...` of a running scheduler, or a local cluster) and ray tasks (`--address` of a ray
cluster, or a local instance). Not joblib's dask and ray backends: the ray one returns rows only when
all are done (a sweep killed midway would keep none), the dask one never reports a task lost with
its workers (KilledWorker), so the sweep would wait forever. Workers get a small `RunTask` (the map
*path*, not the map) and reload the map themselves (cached per worker process), run the simulator
and compute `RunMetrics`; only the row of metrics travels back. dask and ray rerun a task whose
worker died; when they give up, the sweep stops with a `SweepError` and a rerun does the rest.

Before the first run `validate_sweep` checks every map, planner, setting and model folder, so bad
input fails in one line and no store is written. The parent writes each row to the store as it
arrives, so a sweep killed midway keeps every finished run and a rerun does only the rest. A run
that raises is recorded with status 'error' and its error text; the sweep goes on (a rerun tries it
again) and the summary counts the failures and names the first (`coop simulate` then exits 1).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import os
import socket
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coopcli.experiments.errors import BackendUnavailableError, SimulatorUnavailableError, SweepError
from coopcli.experiments.settings import describe_settings, settings_key
from coopcli.experiments.spec import BATCH, RunKey, SweepSpec, expand
from coopcli.map.scenario import ScenarioMap
from coopcli.map.scenario_io import load_scenario
from coopcli.metrics import run_metrics
from coopcli.simulation.run import SimRun

if TYPE_CHECKING:
    from coopcli.experiments.store import ResultsStore

BACKENDS = ("loky", "dask", "ray")
CLUSTER_HINT = "pip install 'coopcli[cluster]'"
# exceptions of a worker that died (segfault, os._exit, lost cluster node) after the engine's own retries
WORKER_DIED = ("TerminatedWorkerError", "BrokenProcessPool", "CommClosedError", "KilledWorker", "WorkerCrashedError",
               "NodeDiedError")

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
    first_error: str | None = None  # 'map/planner/cav_share=S/seed=N: ErrorType: text' of the first failed run (spec order)

    @property
    def ran(self) -> int:
        return self.ok + self.error

    def failure_line(self, store_path: Path) -> str:
        """One line for a sweep whose runs failed: the count, that a rerun retries them, the first error."""
        return (f"{store_path}: {self.error} of {self.total} runs failed (each error is in the store's error "
                f"column; a rerun retries them); first: {self.first_error}")


def describe_run(key: RunKey) -> str:
    """'t-junction/fifo/cav_share=0.4/seed=1': a run in a message."""
    return f"{key.map_name}/{key.planner}/cav_share={key.cav_share:g}/seed={key.seed}"


# ----------------------------------------------------------------------------- the simulator


def simulate_with_options(scenario: ScenarioMap, planner: str, cav_share: float, seed: int, options: dict) -> SimRun:
    """The default run function: `simulate_run` with a `SimConfig` built from the sweep's options.

    options["log_plans"]: a file for the planner's per-cycle records (JSON lines, written at the end).
    """
    from coopcli.simulation.simulate import simulate_run

    options = dict(options)
    log_path = options.pop("log_plans", None)
    simulator = options.pop("simulator", "native")
    map_path = options.pop("map_path", None)
    config = _sim_config(options)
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


def _sim_config(options: dict):
    """The `SimConfig` of a sweep's options (without the exec options), with the prediction models loaded."""
    from coopcli.simulation.config import SimConfig

    options = dict(options)
    pred = options.pop(PREDICTION_MODELS, None)
    config = build_sim_config(SimConfig, options)
    if pred is not None:
        config = dataclasses.replace(config, prediction_driver=prediction_driver(pred))
    return config


def simulate_batch_with_options(scenario: ScenarioMap, keys: list[RunKey], options: dict) -> list[SimRun]:
    """The runs of `keys` (one map) stepped together (`simulation.simulate.simulate_runs`): each run is
    what `simulate_with_options` gives alone, bit for bit. Native simulator only, no plan logs."""
    from coopcli.simulation.simulate import RunSpec, simulate_runs

    options = {k: v for k, v in options.items() if k != "simulator"}
    return simulate_runs(scenario, [RunSpec(k.planner, k.cav_share, k.seed) for k in keys], _sim_config(options))


def batchable(task: RunTask) -> bool:
    """The task may share a batch: the default simulator, natively, without a plan log."""
    options = {**task.sim_options, **task.exec_options}
    return task.run_fn is None and options.get("simulator", "native") == "native" and not options.get("log_plans")


def batches(tasks: list[RunTask], size: int) -> list[list[RunTask]]:
    """The tasks in batches of at most `size` consecutive runs of one map (`expand` keeps a map's runs
    together); a task that cannot share a batch (`batchable`) is a batch of its own."""
    out: list[list[RunTask]] = []
    for task in tasks:
        last = out[-1] if out else None
        if (last is not None and len(last) < size and batchable(task) and batchable(last[0])
                and last[0].key.map == task.key.map):
            last.append(task)
        else:
            out.append([task])
    return out


def validate_sweep(spec: SweepSpec, *, exec_options: dict[str, Any] | None = None, jobs: int | None = None,
                   backend: str = "loky", address: str | None = None, save_tracks_dir: Path | None = None,
                   simulate: bool = True) -> None:
    """Check everything a sweep needs before its first run, so bad input fails with one `CoopError`
    line and writes nothing: the backend and jobs, the output paths of runs, every planner, every map
    (loaded as a scenario map; the error names the file and the field), and with `simulate` (the real
    simulator, not a stand-in run function) the simulation settings, the prediction model folder and,
    for SUMO, each map's net."""
    if save_tracks_dir is not None and Path(save_tracks_dir).exists() and not Path(save_tracks_dir).is_dir():
        raise SweepError("--save-tracks needs a folder, this is a file", path=str(save_tracks_dir))
    log = (exec_options or {}).get("log_plans")
    if log and Path(log).is_dir():
        raise SweepError("--log-plans needs a file name, this is a folder", path=str(log))
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend '{backend}' (one of {', '.join(BACKENDS)})")
    if address and backend == "loky":
        raise SweepError("--address needs --backend dask or ray")
    if jobs is not None and jobs == 0:
        raise SweepError("--jobs must be a positive number or -1 (all cores)")
    check_planners(spec.planners)
    for path in spec.maps:
        load_scenario(Path(path))
    if simulate:
        options = {**spec.sim_options(), **(exec_options or {})}
        check_sim_config(options)
        if options.get("simulator") == "sumo":
            check_sumo_maps(spec.maps)


def check_planners(names: tuple[str, ...]) -> None:
    """Every name is a registered planner (`coopcli.planning.planners.PLANNERS`), with option flags
    that planner has ('opt+complete')."""
    from coopcli.planning.planners import PLANNERS, split_planner_name

    unknown = [p for p in names if p.split("+")[0] not in PLANNERS]
    if unknown:
        raise SweepError(f"unknown planner(s) {', '.join(unknown)} (one of {', '.join(PLANNERS)})")
    for p in names:
        try:
            split_planner_name(p)
        except ValueError as e:
            raise SweepError(str(e)) from None


def check_sim_config(options: dict) -> None:
    """Fail up front (not once per run) when the simulator rejects the settings."""
    from coopcli.simulation.config import SimConfig

    check_simulator(options.get("simulator", "native"))
    if PREDICTION_MODELS in options:
        prediction_driver(options[PREDICTION_MODELS])
    options = {k: v for k, v in options.items() if k not in ("log_plans", "simulator", PREDICTION_MODELS)}
    try:
        build_sim_config(SimConfig, options)
    except (TypeError, ValueError) as e:
        raise SweepError(f"bad simulation settings: {e}") from None


def check_sumo_maps(maps) -> None:
    """Every map has a SUMO net that passes the route-mapping check, or the sweep fails up front."""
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
    """The sim option of `coop simulate --models DIR` (DIR holds gap/ and acc/): the
    absolute folder and the SHA-256 of its model files. Both enter the run id, so other weights
    make other runs; the models are loaded once here, so a bad folder fails the sweep up front."""
    d = Path(model_dir).resolve()
    setting = {"path": str(d), "sha256": _models_sha256(d)}
    prediction_driver(setting)
    return setting


def prediction_driver(setting: Any):
    """The planner's prediction driver (MLP_acc + MLP_gap) of a `prediction_models_setting`."""
    if not (isinstance(setting, dict) and set(setting) == {"path", "sha256"}):
        raise SweepError("prediction_models must come from `coop simulate --models DIR`")
    return _load_prediction_driver(str(setting["path"]), str(setting["sha256"]))


@functools.lru_cache(maxsize=4)
def _load_prediction_driver(path: str, sha256: str):
    from coopcli.models.model_files import load_model
    from coopcli.models.protocol import Driver

    if _models_sha256(Path(path)) != sha256:
        raise SweepError("the prediction models changed since the sweep was set up", path=path)
    gap, acc = load_model(Path(path) / "gap"), load_model(Path(path) / "acc")
    if gap.kind != "gap" or acc.kind != "acc":
        raise SweepError("--models: gap/ must hold an MLP_gap and acc/ an MLP_acc", path=path)
    return Driver(acc.model, gap.model)


def check_simulator(name: str) -> None:
    """An unknown simulator, or SUMO when it is not installed, fails the sweep up front."""
    if name not in SIMULATORS:
        raise SweepError(f"unknown simulator '{name}' (one of {', '.join(SIMULATORS)})")
    if name == "sumo":
        from coopcli.simulation.sumo import INSTALL_HINT, sumo_available

        if not sumo_available():
            raise SimulatorUnavailableError(f"--simulator sumo needs SUMO: {INSTALL_HINT}")


def _replace_table(sub: Any, table: dict, where: str) -> Any:
    """The dataclass sub with the fields of a settings table replaced; a nested table replaces the
    fields of that field's own dataclass (`[simulation.hdv] critical_gap = {mean = 5.0, sd = 0.0, ...}`)."""
    import dataclasses

    fields = {f.name: getattr(sub, f.name) for f in dataclasses.fields(sub)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise SweepError(f"unknown {where} setting(s) {', '.join(unknown)} (known: {', '.join(sorted(fields))})")
    changes = {}
    for name, value in table.items():
        if isinstance(value, dict) and dataclasses.is_dataclass(fields[name]):
            value = _replace_table(fields[name], value, f"{where}.{name}")
        changes[name] = value
    try:
        return dataclasses.replace(sub, **changes)
    except (TypeError, ValueError) as e:
        raise SweepError(f"bad {where} setting: {e}") from None


def build_sim_config(config_cls: type, options: dict) -> Any:
    """`config_cls(**options)`; an option it lacks is an error naming it.

    options["planner"] (a dict) becomes the `planner` field: the default `PlannerConfig` with those
    fields replaced; any other dict value replaces fields of that sub-config (`cav`, `hdv`).
    """
    import dataclasses

    defaults = {f.name: f.default for f in dataclasses.fields(config_cls)}
    kwargs, missing = {}, []
    for k, v in options.items():
        if k in defaults:
            if isinstance(v, dict):
                sub = defaults[k]
                if not dataclasses.is_dataclass(sub):
                    raise SweepError(f"SimConfig.{k} is not a table of settings")
                v = _replace_table(sub, v, k)
            kwargs[k] = v
        else:
            missing.append(k)
    if missing:
        raise SweepError(f"unknown simulation setting(s) {', '.join(missing)} (SimConfig has no such field)")
    return config_cls(**kwargs)


# ----------------------------------------------------------------------------- one run (in a worker)


@functools.lru_cache(maxsize=16)
def _cached_map(path: str, mtime_ns: int) -> ScenarioMap:
    return load_scenario(Path(path))


def load_map_cached(path: str) -> ScenarioMap:
    """A scenario map, loaded once per worker process (reloaded when the file changes)."""
    return _cached_map(str(path), os.stat(path).st_mtime_ns)


def _new_row(task: RunTask) -> tuple[RunResult, dict[str, Any]]:
    k = task.key
    row: RunResult = {"run_id": task.run_id, "map": k.map_name, "map_path": k.map, "planner": k.planner,
                      "cav_share": k.cav_share, "seed": k.seed}
    meta: dict[str, Any] = {"sim_options": task.sim_options, "host": socket.gethostname(), "pid": os.getpid()}
    return row, meta


def _finish_row(row: RunResult, meta: dict[str, Any], task: RunTask, run: SimRun, scenario: ScenarioMap) -> None:
    """The row of a finished run: its metrics (and the run files when asked for)."""
    row["scene_kind"] = scenario.kind.value
    metrics = run_metrics(run, scenario)
    if task.save_tracks:
        save_run_files(run, Path(task.save_tracks), task.run_id)
    row.update(metrics.as_dict())
    row["status"] = "ok"
    meta["run"] = _jsonable(run.meta)
    row["meta"] = meta


def execute_run(task: RunTask) -> RunResult:
    """Run one task and return its store row; an exception becomes an 'error' row (never raised)."""
    k = task.key
    row, meta = _new_row(task)
    t0 = time.perf_counter()
    try:
        scenario = load_map_cached(k.map)
        row["scene_kind"] = scenario.kind.value
        fn = task.run_fn or simulate_with_options
        options = {**task.sim_options, **task.exec_options}
        if options.get("simulator") == "sumo":
            options["map_path"] = k.map  # the co-simulation converts the OpenDRIVE file next to the JSON
        run = fn(scenario, k.planner, k.cav_share, k.seed, options)
        _finish_row(row, meta, task, run, scenario)
    except Exception as e:  # noqa: BLE001 - recorded, the sweep goes on
        row["status"] = "error"
        row["error"] = f"{type(e).__name__}: {e}"
        meta["traceback"] = traceback.format_exc(limit=8)
    row["elapsed_s"] = time.perf_counter() - t0
    row["meta"] = meta
    return row


def execute_batch(tasks: list[RunTask]) -> list[RunResult]:
    """The rows of a batch (`batches`): its runs stepped together (`simulate_batch_with_options`), each
    row's elapsed_s the batch's time over its runs. A batch that raises is run again run by run, so
    every error lands in its own run's row (never raised)."""
    if len(tasks) == 1 or not all(batchable(t) for t in tasks):
        return [execute_run(t) for t in tasks]
    t0 = time.perf_counter()
    try:
        scenario = load_map_cached(tasks[0].key.map)
        runs = simulate_batch_with_options(scenario, [t.key for t in tasks], {**tasks[0].sim_options, **tasks[0].exec_options})
        rows = []
        for task, run in zip(tasks, runs):
            row, meta = _new_row(task)
            meta["batch"] = len(tasks)
            _finish_row(row, meta, task, run, scenario)
            rows.append(row)
    except Exception:  # noqa: BLE001 - one by one, each run records its own error
        return [execute_run(t) for t in tasks]
    for row in rows:
        row["elapsed_s"] = (time.perf_counter() - t0) / len(tasks)
    return rows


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
    import pandas as pd  # here, not at the top: a sweep worker that saves nothing never loads pandas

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
    notify: Callable[[str], None] | None = None,
    batch: int = BATCH,
) -> SweepSummary:
    """Run every run of `spec` that is not yet ok in the store at `store_path`; return counts.

    Everything is checked first (`validate_sweep`): bad input raises before the store is opened. An
    existing `store_path` must be a coop results store. When the store holds runs of other settings,
    `notify` gets one line saying so (the runs are kept apart, see `experiments.settings`).
    jobs: parallel workers (None or -1: all cores). backend: loky | dask | ray (address: the
    scheduler / cluster to join; without it a local one). run_fn replaces the simulator (tests).
    batch: runs of one map a worker steps together (`execute_batch`; 1: one run at a time). The
    results are the same either way; a killed sweep loses the batches in flight.
    """
    if batch < 1:
        raise SweepError(f"batch must be at least 1, got {batch}")
    validate_sweep(spec, exec_options=exec_options, jobs=jobs, backend=backend, address=address,
                   save_tracks_dir=save_tracks_dir, simulate=run_fn is None)
    t0 = time.perf_counter()
    runs = expand(spec)
    from coopcli.experiments.store import ResultsStore  # the parent's only: workers never load the store (or pandas)

    with _removed_if_unreachable(Path(store_path)), ResultsStore(store_path) as store:
        note = other_settings_note(store, spec)
        if note and notify is not None:
            notify(note)
        store.set_info("last_spec", json.dumps(spec.to_dict(), sort_keys=True, default=str))
        done = store.ok_ids()
        todo = [(rid, key) for rid, key in runs if rid not in done]
        tasks = [RunTask(rid, key, spec.sim_options(), _task_exec_options(exec_options, rid, len(runs)), run_fn,
                         str(save_tracks_dir) if save_tracks_dir else None) for rid, key in todo]
        n_ok = 0
        errors: dict[str, str] = {}  # run_id -> error text
        with _progress(len(tasks), len(runs) - len(tasks), enabled=progress) as advance:
            for row in _parallel_map(batches(tasks, batch), jobs=jobs, backend=backend, address=address):
                store.record(row)
                if row["status"] == "ok":
                    n_ok += 1
                else:
                    errors[row["run_id"]] = " ".join(str(row.get("error")).split())  # one line
                advance(row)
                if on_result is not None:
                    on_result(row)
    first = next((f"{describe_run(key)}: {errors[rid]}" for rid, key in todo if rid in errors), None)
    return SweepSummary(len(runs), len(runs) - len(tasks), n_ok, len(errors), time.perf_counter() - t0, first)


@contextlib.contextmanager
def _removed_if_unreachable(store_path: Path) -> Iterator[None]:
    """A store this sweep created is removed again when the backend cannot be reached (it holds no run)."""
    fresh = not store_path.exists()
    try:
        yield
    except BackendUnavailableError:
        if fresh:
            for p in (store_path, Path(f"{store_path}-wal"), Path(f"{store_path}-shm")):
                p.unlink(missing_ok=True)
        raise


def other_settings_note(store: ResultsStore, spec: SweepSpec) -> str | None:
    """One line when `store` holds runs of settings other than `spec`'s, else None."""
    mine = settings_key(spec.sim_options())
    counts = store.settings_counts()
    others = {k: n for k, n in counts.items() if k != mine}
    if not others:
        return None
    labels = describe_settings([mine, *others])
    shown = "; ".join(f"{n} run{'s' * (n != 1)} with {labels[k]}" for k, n in others.items())
    return (f"{store.path}: the store also holds runs of other settings ({shown}; this sweep: {labels[mine]}); "
            "they are kept apart, never pooled: `coop report` writes one report per settings")


def _task_exec_options(exec_options: dict[str, Any] | None, rid: str, n_runs: int) -> dict[str, Any]:
    """Exec options of one run: a plan log FILE becomes FILE.<run id> when the sweep has several runs."""
    opts = dict(exec_options or {})
    if opts.get("log_plans") and n_runs > 1:
        p = Path(opts["log_plans"])
        opts["log_plans"] = str(p.with_name(f"{p.stem}.{rid}{p.suffix}"))
    return opts


def _parallel_map(tasks: list[list[RunTask]], *, jobs: int | None, backend: str, address: str | None) -> Iterator[RunResult]:
    """Rows of `execute_batch` over the batches `tasks` as they finish (in any order), on the chosen backend."""
    if not tasks:
        return
    n_jobs = -1 if jobs is None else jobs
    try:
        if backend == "loky":
            from joblib import Parallel, delayed, parallel_config

            with parallel_config(backend="loky", n_jobs=n_jobs):
                par = Parallel(return_as="generator_unordered", batch_size=1, pre_dispatch="2*n_jobs")
                for rows in par(delayed(execute_batch)(t) for t in tasks):
                    yield from rows
        elif backend == "dask":
            with _dask_client(address, n_jobs) as client:
                yield from _dask_rows(client, tasks, n_jobs)
        else:
            with _ray_connection(address, n_jobs) as ray:
                yield from _ray_rows(ray, tasks, n_jobs)
    except Exception as e:
        if type(e).__name__ in WORKER_DIED:
            raise SweepError(f"a worker died ({type(e).__name__}); finished runs are stored, rerun to resume") from e
        raise


def _dask_rows(client, tasks: list[list[RunTask]], n_jobs: int) -> Iterator[RunResult]:
    """Rows of `execute_batch` as dask futures finish: `n_jobs` (or every worker thread) in flight."""
    from distributed import as_completed

    width = n_jobs if n_jobs > 0 else max(sum(client.nthreads().values()), 1)
    todo = iter(tasks)
    running = as_completed([client.submit(execute_batch, t, pure=False) for t in itertools.islice(todo, width)])
    for future in running:
        rows = future.result()  # KilledWorker when dask gave up on a task whose workers died
        for t in itertools.islice(todo, 1):
            running.add(client.submit(execute_batch, t, pure=False))
        yield from rows


def _ray_rows(ray, tasks: list[list[RunTask]], n_jobs: int) -> Iterator[RunResult]:
    """Rows of `execute_batch` as ray tasks finish: `n_jobs` (or every CPU of the cluster) in flight."""
    remote = ray.remote(num_cpus=1)(execute_batch)
    width = n_jobs if n_jobs > 0 else max(int(ray.cluster_resources().get("CPU", 1)), 1)
    todo = iter(tasks)
    running = [remote.remote(t) for t in itertools.islice(todo, width)]
    try:
        while running:
            done, running = ray.wait(running, num_returns=1)
            running += [remote.remote(t) for t in itertools.islice(todo, 1)]
            yield from ray.get(done[0])  # WorkerCrashedError when ray gave up on a task whose workers died
    finally:
        for ref in running:  # a sweep that stops leaves no runs behind on a shared cluster
            ray.cancel(ref)


@contextlib.contextmanager
def _dask_client(address: str | None, n_jobs: int):
    """A dask client of the scheduler at `address`, or of a local cluster of `n_jobs` worker processes."""
    try:
        from distributed import Client
    except ImportError:
        raise BackendUnavailableError(f"the dask backend needs dask.distributed: {CLUSTER_HINT}") from None
    try:
        client = Client(address) if address else Client(n_workers=os.cpu_count() if n_jobs < 0 else n_jobs,
                                                       threads_per_worker=1, processes=True, dashboard_address=None)
    except OSError as e:
        raise BackendUnavailableError(f"cannot reach the dask scheduler at {address}: {e}") from None
    try:
        yield client
    finally:
        client.close()  # releases the futures still running: the scheduler drops them


@contextlib.contextmanager
def _ray_connection(address: str | None, n_jobs: int):
    """The `ray` module, connected to the cluster at `address` or to a local instance of `n_jobs` CPUs
    (started here and shut down after; an existing connection is used as it is)."""
    try:
        import ray
    except ImportError:
        raise BackendUnavailableError(f"the ray backend needs ray: {CLUSTER_HINT}") from None
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address) if address else ray.init(num_cpus=None if n_jobs < 0 else n_jobs)
        except ConnectionError as e:
            raise BackendUnavailableError(f"cannot reach the ray cluster at {address}: {e}") from None
    try:
        yield ray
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
