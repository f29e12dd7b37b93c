"""`coop evaluate-prediction` as a whole: the drivers from model folders, the evaluation in one or
both route modes, and the closed-loop rollouts of other MLP_acc models."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import pandas as pd

from coopcli.errors import CoopError, UsageError
from coopcli.evaluation.closed_loop import closed_loop_eval
from coopcli.evaluation.prediction_eval import EvalParams, EvalResult, evaluate_prediction
from coopcli.map.scenario import ScenarioMap
from coopcli.models.idm import IDM
from coopcli.models.model_files import ModelFileError, load_model
from coopcli.models.protocol import Driver

# (stage, done, total) of the scene loops; the stage is 'evaluate, <route mode>' or 'closed loop'
OnProgress = Callable[[str, int, int], None]


def load_drivers(model_dir: Path) -> dict[str, Driver]:
    """{"learned": MLP_acc + MLP_gap, "idm": IDM + MLP_gap} from a folder holding gap/ and acc/."""
    gap = load_model(model_dir / "gap")
    acc = load_model(model_dir / "acc")
    if gap.kind != "gap" or acc.kind != "acc":
        raise ModelFileError("gap/ must hold an MLP_gap and acc/ an MLP_acc", path=str(model_dir))
    return {"learned": Driver(acc.model, gap.model), "idm": Driver(IDM(), gap.model)}


def acc_drivers(specs: Sequence[str], base: dict[str, Driver]) -> dict[str, Driver]:
    """{"idm": ..., NAME: MLP_acc of DIR + the base MLP_gap} from NAME=DIR specs (`--acc`)."""
    gap = base["idm"].gap
    out = {"idm": base["idm"]}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise UsageError(f"takes NAME=DIR, got {spec!r}", where="--acc")
        m = load_model(Path(path))
        if m.kind != "acc":
            raise ModelFileError("--acc needs an MLP_acc folder", path=path)
        out[name] = Driver(m.model, gap)
    return out


def route_mode_name(known_routes: bool) -> str:
    return "known routes" if known_routes else "assumed routes"


def evaluate_route_modes(tracks: pd.DataFrame, scenario: ScenarioMap, drivers: dict[str, Driver], params: EvalParams,
                         both_routes: bool = False, on_progress: OnProgress | None = None, route_model=None,
                         ) -> tuple[EvalResult, EvalResult | None]:
    """The evaluation in `params`' route mode and, with `both_routes`, in the other one as well
    (the gap samples, which do not depend on the route mode, are extracted once for both). route_model:
    a route classifier (`models.route_choice`) picking each HDV's route (None: the rule). Raises
    CoopError when the tracks give no scene."""

    def progress(known_routes: bool) -> Callable[[int, int], None] | None:
        stage = f"evaluate, {route_mode_name(known_routes)}"
        return None if on_progress is None else (lambda done, total: on_progress(stage, done, total))

    gap = None
    if both_routes:
        from coopcli.labels.extract import extract_labels

        gap = extract_labels(tracks, scenario).gap
    res = evaluate_prediction(tracks, scenario, drivers, params, progress(params.known_routes),
                              gap_samples=gap, route_model=route_model)
    if res.n_scenes == 0:
        raise CoopError("no scene to evaluate in the tracks")
    other = None
    if both_routes:
        flip = replace(params, known_routes=not params.known_routes)
        other = evaluate_prediction(tracks, scenario, drivers, flip, progress(flip.known_routes),
                                    gap_samples=gap, route_model=route_model)
    return res, other


def closed_loop(tracks: pd.DataFrame, scenario: ScenarioMap, drivers: dict[str, Driver], params: EvalParams,
                horizon: float, on_progress: OnProgress | None = None) -> dict[str, dict]:
    """`closed_loop_eval` of every driver over `horizon` [s]."""
    cb = None if on_progress is None else (lambda done, total: on_progress("closed loop", done, total))
    return closed_loop_eval(tracks, scenario, dict(drivers), params, horizon, cb)
