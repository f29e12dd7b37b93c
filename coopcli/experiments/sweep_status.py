"""How far a sweep is: its runs and how many of them a results store already holds as ok (for the
progress bar before a sweep starts, and for the message when one is interrupted)."""

from __future__ import annotations

from pathlib import Path

from coopcli.experiments.errors import SweepError
from coopcli.experiments.spec import SweepSpec, expand
from coopcli.experiments.store import ResultsStore


def runs_done(spec: SweepSpec, store_path: Path) -> tuple[int, int]:
    """(runs of `spec`, of them ok in the store at `store_path`); none done when there is no store yet."""
    ids = [rid for rid, _ in expand(spec)]
    if not Path(store_path).is_file():
        return len(ids), 0
    try:
        with ResultsStore(store_path, create=False) as store:
            ok = store.ok_ids()
    except SweepError:  # not (yet) a results store: the sweep itself says what is wrong with it
        return len(ids), 0
    return len(ids), sum(rid in ok for rid in ids)
