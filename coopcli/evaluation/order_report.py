"""report.md section of `coop evaluate-prediction`: crossing order per conflicting pair and per scene."""

from __future__ import annotations

from coopcli.evaluation.prediction_eval import ARRIVAL, OVERALL


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and x != x) else f"{x:.3f}"


def crossing_order_md(summary: dict) -> list[str]:
    """Lines of the section: per recording ("all" first) and model with a crossing-order figure (the
    predictors and the arrival-order baseline), the per-pair and the per-scene accuracy and their
    counts. summary: `EvalResult.summary`."""
    lines = ["", "## Crossing order", "",
             "Per pair: every conflicting pair (scene, zone) of which both vehicles were seen entering the zone "
             "within the horizon, correct when predicted in the observed order. Per scene (the paper's figure): "
             "a scene is correct when every conflicting pair in it is. Baseline `arrival_order`: each vehicle "
             "reaches its stop line at its current speed (FIFO's arrival-time estimate).", "",
             "| recording | model | per pair | per scene | pairs | order scenes |", "|---|---|---|---|---|---|"]
    for rec in [OVERALL, *(r for r in summary if r != OVERALL)]:
        models = summary.get(rec, {})
        ordered = [m for m in models if m != ARRIVAL] + ([ARRIVAL] if ARRIVAL in models else [])
        for m in ordered:
            d = models[m]
            if d.get("crossing_order_accuracy") is None and d.get("crossing_order_scene_accuracy") is None:
                continue
            lines.append(f"| {rec} | {m} | {_fmt(d['crossing_order_accuracy'])} | "
                         f"{_fmt(d['crossing_order_scene_accuracy'])} | {d['order_pairs']} | {d['order_scenes']} |")
    return lines
