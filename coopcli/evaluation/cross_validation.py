"""Cross-validation by recording of MLP_gap and a bootstrap by recording of its margin over the
baselines (docs/evaluation.md; run on every shipped map by `bench/synthetic_pipeline.py`).

* Folds: the recordings in natural order ("rdb1_2" before "rdb1_10") cut into blocks of `block`
  recordings; every block is one fold (the last block is the held-out split of the pipeline).
* Out of fold: each fold's gap samples are predicted by an MLP_gap trained (`train_gap`, the one
  supervised loop) on the other folds only, so no sample is judged by a model that saw its
  recording. Beside it the critical-gap rule, the majority class and the reference classifiers
  of `gap_reference` under the same folds.
* Bootstrap: 90 % interval of (model - the better baseline: critical gap or majority class) over
  `BOOTSTRAP_RESAMPLES` resamples of whole recordings (their samples are correlated).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.evaluation.gap_reference import cv_reference
from coopcli.evaluation.prediction_eval import CRITICAL_GAP, OVERALL, gap_accuracy, gap_accuracy_of, gap_decisions
from coopcli.models.protocol import GapModel

BOOTSTRAP_RESAMPLES = 1000
CI_PERCENTILES = (5, 95)  # a 90 % interval


def recording_order(rec_id: str) -> tuple:
    """Natural order of recording ids ("rdb1_2" before "rdb1_10")."""
    m = re.search(r"(\d+)$", rec_id)
    return (rec_id[: m.start()], int(m.group(1))) if m else (rec_id, -1)


def block_folds(recordings: list[str], block: int) -> dict[str, int]:
    """recording id -> fold: the recordings in natural order cut into blocks of `block`."""
    if block < 1:
        raise ValueError("block must be >= 1 recording")
    ordered = sorted({str(r) for r in recordings}, key=recording_order)
    return {r: k // block for k, r in enumerate(ordered)}


def bootstrap_margin(acc: dict, gap: pd.DataFrame, model: str, rng: np.random.Generator,
                     resamples: int = BOOTSTRAP_RESAMPLES) -> list[float]:
    """[low, high] 90 % interval of (model - the better baseline) over resamples of whole
    recordings; acc: `gap_accuracy` per recording of the samples `gap`. [] without recordings."""
    recs = sorted(k for k in acc if k != OVERALL)
    if not recs:
        return []
    n = np.array([acc[r]["samples"] for r in recs], float)
    pos = gap.groupby(gap["recording_id"].astype(str))["i_first"].sum().reindex(recs).to_numpy(float)
    hits = {k: np.array([acc[r][k] for r in recs]) * n for k in (model, CRITICAL_GAP)}
    diffs = []
    for _ in range(resamples):
        k = rng.integers(0, len(recs), len(recs))
        tot = n[k].sum()
        share = pos[k].sum() / tot
        best = max(hits[CRITICAL_GAP][k].sum() / tot, share, 1 - share)
        diffs.append(hits[model][k].sum() / tot - best)
    return [round(float(q), 3) for q in np.percentile(diffs, CI_PERCENTILES)]


def out_of_fold_gap(gap: pd.DataFrame, fold: np.ndarray, cfg, work: Path) -> tuple[np.ndarray, list[int], list[Path]]:
    """(n,) bool decisions of MLP_gap trained on the other folds (work/fold<k>/gap: each fold's
    model), the epoch each run kept, the model folders. cfg: a `training.train_mlp.TrainConfig`."""
    from coopcli.models.model_files import load_model  # noqa: PLC0415
    from coopcli.training.train_mlp import save_trained, train_gap  # noqa: PLC0415 (torch on use)

    pred = np.zeros(len(gap), bool)
    kept, dirs = [], []
    for k in range(int(fold.max()) + 1 if len(fold) else 0):
        d = Path(work) / f"fold{k}"
        d.mkdir(parents=True, exist_ok=True)
        gap[fold != k].to_parquet(d / "gap.parquet")
        tr = train_gap([d], cfg)
        save_trained(tr, d / "gap")
        kept.append(tr.meta["validation"]["epoch_kept"])
        dirs.append(d / "gap")
        sel = fold == k
        if sel.any():
            pred[sel] = gap_decisions(gap[sel], {"m": load_model(d / "gap").model})["m"]
    return pred, kept, dirs


def cross_validate_gap(gap: pd.DataFrame, recordings: list[str], block: int, cfg, work: Path,
                       held_out: pd.DataFrame | None = None, pooled: GapModel | None = None, seed: int = 0) -> dict:
    """Per-map MLP_gap by block cross-validation (module docstring) on the gap samples `gap` of
    the recordings `recordings` (every recording of the map, also those without gap samples).
    Returns accuracy (MLP_gap "per_map", majority class, critical gap; over all folds), its 90 %
    bootstrap interval, the reference classifiers; with `held_out` (the last block's samples) the
    last fold's model and `pooled` on them alone."""
    from coopcli.models.model_files import load_model  # noqa: PLC0415

    fold_of = block_folds(recordings, block)
    fold = gap["recording_id"].astype(str).map(fold_of).to_numpy()
    pred = gap_decisions(gap, {})  # the critical-gap rule
    pred["per_map"], kept, dirs = out_of_fold_gap(gap, fold, cfg, work)
    ref, ref_info = cv_reference(gap, fold)
    cv = gap_accuracy_of(gap, {**pred, **ref})
    rng = np.random.default_rng(seed)
    out = {
        "accuracy": {k: cv.get(OVERALL, {}).get(k) for k in ("per_map", "majority_class", "critical_gap")},
        "samples": int(len(gap)), "samples_i_first": int(gap["i_first"].sum()), "recordings": len(fold_of),
        "folds": max(fold_of.values()) + 1, "epoch_kept": kept,
        "ci90": {"per_map": bootstrap_margin(cv, gap, "per_map", rng)},
        "reference": {**{k: cv.get(OVERALL, {}).get(k) for k in ref}, **ref_info},
    }
    if held_out is not None:
        models = {"per_map": load_model(dirs[-1]).model, **({"pooled": pooled} if pooled is not None else {})}
        held = gap_accuracy(held_out, models)
        out["held_out"] = {k: held.get(OVERALL, {}).get(k) for k in (*models, "majority_class", "critical_gap")}
        out["held_out_ci90"] = {m: bootstrap_margin(held, held_out, m, rng) for m in models}
    return out
