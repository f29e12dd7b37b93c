"""Bar chart of the per-map gap-acceptance accuracy of `bench/synthetic_pipeline.py`.

    .venv/bin/python bench/gap_plot.py SUMMARY.json -o gap_accuracy.png [--title TEXT]

SUMMARY.json: the pipeline's last output line (or a log whose last line it is). Per map: MLP_gap of
this map (cross-validated), the majority class and the critical-gap rule, with the 90 % interval of
MLP_gap's margin over the better baseline drawn as a whisker on the MLP_gap bar. The PNG is written
to a temporary file and renamed, so a failed run leaves no partial picture.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path


def plot(summary: dict, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    acc = summary["gap_accuracy"]
    maps = list(acc)
    x = np.arange(len(maps))
    w = 0.27
    fig, ax = plt.subplots(figsize=(1.5 * len(maps) + 2, 4.4))
    series = (("per_map", "MLP_gap (this map, CV)", "tab:blue"), ("critical_gap", "critical-gap rule", "tab:orange"),
              ("majority_class", "majority class", "tab:gray"))
    for k, (key, label, color) in enumerate(series):
        ax.bar(x + (k - 1) * w, [acc[m][key] for m in maps], w, label=label, color=color)
    for i, m in enumerate(maps):
        ci = summary.get("gap_margin_ci90", {}).get(m)
        if ci:  # the margin interval placed on the better baseline: where MLP_gap's bar may lie
            best = max(acc[m]["critical_gap"], acc[m]["majority_class"])
            ax.errorbar(x[i] - w, best + (ci[0] + ci[1]) / 2, yerr=[[(ci[1] - ci[0]) / 2]], color="black", capsize=3, lw=1)
        beats = summary.get("gap_beats_baselines", {}).get(m)
        ax.text(x[i], 1.01, "beats both" if beats else "does not", ha="center", fontsize=8,
                color="tab:green" if beats else "tab:red")
    lo = min(min(acc[m][k] for k, _, _ in series) for m in maps)
    ax.set_ylim(max(0.0, lo - 0.05), 1.05)
    ax.set_xticks(x, maps, rotation=20)
    ax.set_ylabel("gap-acceptance accuracy")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False)
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=out.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, out)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("summary", type=Path)
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--title", default="synthetic recordings, per-map MLP_gap by 3-fold cross-validation")
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    args = ap.parse_args()
    try:
        lines = [ln for ln in args.summary.read_text().splitlines() if ln.strip()]
        summary = json.loads(lines[-1])
        summary["gap_accuracy"]
    except (OSError, IndexError, ValueError, KeyError, TypeError) as e:
        print(f"gap_plot: error: {args.summary}: no pipeline summary on its last line ({type(e).__name__})", file=sys.stderr)
        return 2
    if args.output.exists() and not args.force:
        print(f"gap_plot: error: {args.output} exists (use --force)", file=sys.stderr)
        return 2
    if not args.output.parent.is_dir():
        print(f"gap_plot: error: no folder {args.output.parent}", file=sys.stderr)
        return 2
    plot(summary, args.output, args.title)
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
