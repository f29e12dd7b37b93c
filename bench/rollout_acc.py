"""MLP_acc by behaviour cloning vs by the rollout loss, trained on some maps, judged on others (issue 18, item 7).

    .venv/bin/python bench/rollout_acc.py [--train-maps main-road,t-junction,roundabout-4]
        [--test-maps right-before-left,roundabout-3,narrowing] [--train 6] [--test 3] [--recording-minutes 2]
        [--seed 1] [--epochs 150] [--rollout-epochs 15] [--stride 5] [--known-routes] [--work DIR]

Synthetic recordings of every map (`bench/synthetic_pipeline.py`'s `prepare_map`: synth-dataset ->
import -> labels); MLP_gap and both MLP_acc trained on the training recordings of the training
maps; `evaluate_prediction` on the held-out recordings of the test maps
(`coopcli.evaluation.map_transfer.acc_transfer`). Prints RMSE@10 s bc / rollout / idm / cv per
test map and, last line, one JSON object {"rmse_10s": {map: {model: m}}, "train": ..., "seconds": s}.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/synthetic_pipeline.py, bench/pinning.py


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-maps", default="main-road,t-junction,roundabout-4")
    ap.add_argument("--test-maps", default="right-before-left,roundabout-3,narrowing")
    ap.add_argument("--train", type=int, default=6, help="recordings per map (training maps use these)")
    ap.add_argument("--test", type=int, default=3, help="held-out recordings per map (test maps use these)")
    ap.add_argument("--recording-minutes", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=150, help="behaviour-cloning epochs (both models)")
    ap.add_argument("--rollout-epochs", type=int, default=15)
    ap.add_argument("--stride", type=float, default=5.0, help="[s] between the starts of the rollout windows")
    ap.add_argument("--known-routes", action="store_true")
    ap.add_argument("--work", type=Path, default=None)
    args = ap.parse_args()
    from pinning import pin
    from synthetic_pipeline import MAPS, prepare_map

    tr_names = [n for n in args.train_maps.split(",") if n]
    te_names = [n for n in args.test_maps.split(",") if n]
    bad = [n for n in tr_names + te_names if n not in MAPS]
    if bad or not tr_names or not te_names or set(tr_names) & set(te_names):
        print(f"rollout_acc: error: maps must be shipped ones ({', '.join(MAPS)}), train and test disjoint", file=sys.stderr)
        return 2
    print(pin("0"))
    import pandas as pd

    from coopcli.evaluation.map_transfer import Site, acc_transfer
    from coopcli.evaluation.prediction_eval import EvalParams
    from coopcli.map.scenario_io import load_scenario
    from coopcli.training.rollout_acc import RolloutConfig
    from coopcli.training.train_mlp import TrainConfig

    t0 = time.perf_counter()
    tmp = None if args.work else tempfile.TemporaryDirectory(prefix="coop-rollout-acc-")
    work = (args.work or Path(tmp.name)).resolve()
    try:
        for n in tr_names + te_names:
            if not (work / "tracks" / n / "test.parquet").is_file():
                prepare_map(n, work, args.train, args.test, args.recording_minutes, args.seed)
        t_prep = time.perf_counter() - t0

        def site(n: str, part: str) -> Site:
            return Site(n, pd.read_parquet(work / "tracks" / n / f"{part}.parquet"), load_scenario(REPO / "maps" / f"{n}.json"),
                        work / "labels" / part / n)

        cfg = RolloutConfig(epochs=args.rollout_epochs, stride=args.stride, bc=TrainConfig(epochs=args.epochs, seed=0))
        res = acc_transfer([site(n, "train") for n in tr_names], [site(n, "test") for n in te_names], cfg,
                           params=EvalParams(known_routes=args.known_routes))
    finally:
        if tmp is not None:
            tmp.cleanup()
    routes = "known" if args.known_routes else "assumed"
    print(f"MLP_acc trained on {', '.join(tr_names)} ({args.train} recordings each), RMSE@10 s [m] on the held-out "
          f"recordings of other maps, {routes} routes; prepare {t_prep:.0f} s, total {time.perf_counter() - t0:.0f} s")
    print(f"{'map':20s} {'bc':>7s} {'rollout':>8s} {'idm':>7s} {'cv':>7s}")
    for n, r in res["rmse"].items():
        print(f"{n:20s} " + " ".join(f"{r.get(m, float('nan')):{w}.2f}" for m, w in (("bc", 7), ("rollout", 8), ("idm", 7), ("cv", 7))))
    ro = res["train"]["rollout"]
    print(f"rollout training: epoch {ro['epoch_kept']} kept, validation RMSE@10 s {ro['val_rmse_end']:.2f} m "
          f"(bc start {ro['val_rmse_end_bc']:.2f} m), {ro['windows_train']} training windows")
    print(json.dumps({"rmse_10s": res["rmse"], "routes": routes, "train_maps": tr_names,
                      "rollout": {k: ro[k] for k in ("epoch_kept", "val_rmse_end", "val_rmse_end_bc", "windows_train")},
                      "seconds": round(time.perf_counter() - t0, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
