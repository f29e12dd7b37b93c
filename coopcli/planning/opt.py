"""OPT: local search around the previous best set P*_{k-1}, all candidates in ONE batched prediction.

The paper's OPT (`opt`, the default `OptParams`). Candidates, in this order (the most promising
first, so a cap or a budget cuts the tail):
1. P*_{k-1} itself (restricted to the CAV pairs that still conflict; no previous plan: empty);
2. the empty set;
3. combinations ("add two or more"): of the best single changes of the previous cycle's ranking
   (those cheaper than P*_{k-2} there, best first, at most `combo_top`), every two applied
   together to P*_{k-1} and all of them together;
4. single changes, first those the previous cycle ranked as improving (best first), then by pair
   in order of the later vehicle's arrival time (pairs that meet soonest first); per pair in the
   set: reverse it, remove it; per conflicting pair not in the set: add it with the earlier-
   arriving CAV first, then the other way round.
Every candidate is consistent: only conflicting CAV pairs, no pair in both orientations, acyclic
(single changes are checked against the transitive closure of P*_{k-1}, combinations with
`has_cycle`). Pairs a CAV can no longer give up (`committed_pairs`) are put into every candidate
before duplicates are dropped; at most `candidate_cap` sets are predicted in a cycle, counting
any re-prediction.

Predictions with a collision or an unfulfilled pair are dropped (`Prediction.feasible`); of the rest
the lowest cost wins (`plan_cost`: weighted time loss + switching cost; ties: the earlier
candidate). None feasible: no maneuver this cycle (`fallback`).

The anytime rule (the paper: a cycle over budget keeps the maneuver in force), by prediction count
(`budget_predictions`: deterministic, the same plans on any machine) or by wall clock (`realtime`,
`budget`). Over budget the cycle keeps the previous maneuver (`fallback="keep"`) or sends HEUR's
set (`fallback="heur"`: HEUR's set is then always a candidate, after the empty set), marked
`Plan.fallback`.

Our improvements, each an option (planner names `opt+complete`, `opt+cut`, `opt+complete+cut`:
`make_planner`, `OPTIONS`):
- `complete`: every candidate is completed with its missing conflicting pairs in arrival order
  (FIFO's rule and window; so the empty set becomes FIFO's set), and the infeasible ones lose the
  pairs whose first vehicle is predicted not to leave the zone and are predicted once more (within
  the cap). Measured in docs/planners.md ("Is completion still needed?"): at 100 % CAVs it cuts the
  paper OPT's waiting time by a third;
- `cut`: over budget, predict only the most promising candidates that fit (the count, or the
  measured time per candidate of earlier cycles) instead of keeping the maneuver.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from coopcli.planning.constraints import (
    committed_pairs,
    conflicting_cavs,
    constraints_of,
    live_pair_zones,
    nc_lists,
    with_committed,
)
from coopcli.planning.heur import HeurPlanner, order_by_urgency
from coopcli.planning.planners import Ask, PredictingPlanner, Steps, arrival_times, plan_cost
from coopcli.planning.problem import CYCLE_BUDGET, Constraints, Plan, PlannerConfig, PlanningProblem
from coopcli.planning.urgency import UrgencyFn
from coopcli.prediction.priority_sets import has_cycle
from coopcli.prediction.rollout import Prediction

FALLBACKS = ("keep", "heur")
OPTIONS = ("complete", "cut")  # our improvements: the flags of `opt+...` planner names
ADD, REMOVE, REVERSE = "add", "remove", "reverse"
Change = tuple[str, int, int]  # (kind, i, j): add <i, j>; remove <i, j>; reverse <i, j> into <j, i>


@dataclass(frozen=True)
class OptParams:
    """OPT's own options (the shared constants are in PlannerConfig: candidate_cap, costs, horizon).
    The defaults are the paper's OPT; `complete` and `cut` are ours (module docstring)."""

    realtime: bool = False  # wall-clock anytime rule: a cycle over `budget` keeps the maneuver in force
    budget: float = CYCLE_BUDGET  # [s] wall-clock budget of a cycle
    budget_predictions: int | None = None  # deterministic anytime rule: a cycle that needs more
    # predictions keeps the maneuver in force (None: no count budget; docs/planners.md, "Anytime rule")
    fallback: str = "keep"  # "keep" | "heur": what a cycle over budget sends
    combo_top: int = 4  # best single changes of the previous cycle that are combined
    ema: float = 0.3  # smoothing of the measured prediction time per candidate (realtime + cut)
    complete: bool = False  # ours: every candidate completed in arrival order (FIFO's rule and window);
    # infeasible ones lose the pairs whose first vehicle is predicted not to leave the zone, predicted again
    cut: bool = False  # ours: over budget, predict the most promising candidates that fit instead
    fifo_margin: float = 0.0  # [s] with `complete`: another set must be predicted this much cheaper
    # than the FIFO-ordered one (the completed empty set)

    def __post_init__(self) -> None:
        if self.fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {self.fallback!r}")
        if not self.budget > 0 or self.combo_top < 0 or not 0 < self.ema <= 1:
            raise ValueError("budget > 0, combo_top >= 0 and 0 < ema <= 1 needed")
        if self.budget_predictions is not None and self.budget_predictions < 1:
            raise ValueError(f"budget_predictions must be >= 1 (or None), got {self.budget_predictions}")


@dataclass(frozen=True)
class _Memory:
    """What the next cycle reuses: the time and set of the plan returned, the improving changes ranked."""

    t: float
    priority: bytes
    ranked: tuple[Change, ...]


@dataclass(frozen=True)
class Candidates:
    """A cycle's candidate sets (B, N, N) bool (B <= candidate_cap), the single change each one is
    (None otherwise), and the index of the empty set, of the FIFO-ordered set (`complete`: the
    completed empty set) and of HEUR's set (None: not among them)."""

    sets: np.ndarray
    changes: list[Change | None]
    empty_at: int | None
    fifo_at: int | None
    heur_at: int | None

    def __len__(self) -> int:
        return len(self.sets)


def apply_change(p: np.ndarray, change: Change) -> np.ndarray | None:
    """p with the change applied (a copy), None when it does not apply (pair absent / present)."""
    kind, i, j = change
    if kind == ADD:
        if p[i, j] or p[j, i]:
            return None
        q = p.copy()
        q[i, j] = True
    elif kind == REMOVE:
        if not p[i, j]:
            return None
        q = p.copy()
        q[i, j] = False
    else:
        if not p[i, j]:
            return None
        q = p.copy()
        q[i, j], q[j, i] = False, True
    return q


def _rows(p: np.ndarray) -> list[int]:
    """The rows of p (N, N) bool as Python ints (bit j of row i: p[i, j])."""
    n = p.shape[0]
    nb = (n + 7) // 8
    packed = np.packbits(p, axis=1, bitorder="little").tobytes()
    return [int.from_bytes(packed[i * nb:(i + 1) * nb], "little") for i in range(n)]


def _union(rows: list[int], bits: int) -> int:
    """The union of rows[k] over the set bits k of `bits` (rows as `_rows`)."""
    out = 0
    while bits:
        low = bits & -bits
        out |= rows[low.bit_length() - 1]
        bits ^= low
    return out


def _reach(rows: list[int]) -> list[int]:
    """The transitive closure of the relation given by rows (`_rows`): bit j of row i: a path of pairs
    (length >= 1) leads from i to j. Each row takes in the rows it reaches until nothing changes: work
    in the number of pairs (a few per cycle), no array call."""
    reach = list(rows)
    changed = True
    while changed:
        changed = False
        for i, r in enumerate(reach):
            more = r | _union(reach, r)
            if more != r:
                reach[i], changed = more, True
    return reach


def _closure(p: np.ndarray) -> np.ndarray:
    """reach[i, j] (N, N) bool: a path of pairs leads from i to j (length >= 1)."""
    n = p.shape[0]
    nb = (n + 7) // 8
    out = np.frombuffer(b"".join(r.to_bytes(nb, "little") for r in _reach(_rows(p))), dtype=np.uint8)
    return np.unpackbits(out.reshape(n, nb), axis=1, count=n, bitorder="little").astype(bool)


def complete_set(q: np.ndarray, first: np.ndarray) -> np.ndarray:
    """q plus every pair <i, j> of `first` (N, N) whose pair is not yet in q in either orientation
    and that closes no cycle; pairs are added in row-major order of `first` (a copy)."""
    out = q.copy()
    free = first & ~(q | q.T)
    if not free.any():
        return out
    reach = _closure(q)
    for i, j in zip(*np.nonzero(free)):
        if not reach[j, i]:
            out[i, j] = True
            # everything reaching i (and i) now reaches j and everything j reaches
            src, dst = reach[:, i].copy(), reach[j].copy()
            src[i], dst[j] = True, True
            reach |= src[:, None] & dst[None, :]
    return out


def _single_changes(ranked: Sequence[Change], conf: np.ndarray, committed: np.ndarray, base: list[int],
                    reach: list[int], arr: np.ndarray) -> Iterator[Change]:
    """The single changes of base that are candidates, in order: the previous ranking, then by pair
    in order of the later vehicle's arrival time arr (N,) [s]; per pair in base: reverse it, remove
    it; per conflicting pair not in it: add it with the earlier-arriving CAV first, then the other
    way round. Only changes of conflicting, uncommitted pairs that apply to base and close no cycle.
    base, reach: the rows (`_rows`) of the set and of its closure (`_reach`)."""
    conf_l, com_l = conf.tolist(), committed.tolist()
    alt = [_union(reach, row) for row in base]  # alt[i] bit j: i reaches j over >= 2 pairs

    def ok(ch: Change) -> bool:
        kind, i, j = ch
        if not conf_l[i][j] or com_l[i][j]:
            return False
        if kind == ADD:
            return not (reach[j] >> i & 1 or base[i] >> j & 1 or base[j] >> i & 1)
        return bool(base[i] >> j & 1) and not (kind == REVERSE and alt[i] >> j & 1)

    yield from filter(ok, ranked)
    ii, jj = np.nonzero(conf)
    up = ii < jj
    iu, ju = ii[up], jj[up]
    arr_l = arr.tolist()
    for k in np.argsort(np.maximum(arr[iu], arr[ju]), kind="stable").tolist():
        i, j = int(iu[k]), int(ju[k])
        if base[j] >> i & 1:
            i, j = j, i
        if base[i] >> j & 1:
            chs: tuple[Change, ...] = ((REVERSE, i, j), (REMOVE, i, j))
        else:
            a, b = (i, j) if (arr_l[i], i) <= (arr_l[j], j) else (j, i)
            chs = ((ADD, a, b), (ADD, b, a))
        yield from filter(ok, chs)


def _changed(base: np.ndarray, chs: Sequence[Change]) -> np.ndarray:
    """(K, N, N) bool, read-only: base (N, N) with each change applied (`apply_change`; every change
    applies), edited as bytes (a few item writes per set, no array call per set)."""
    n = base.shape[0]
    flat = base.tobytes()
    out = []
    for kind, i, j in chs:
        q = bytearray(flat)
        q[i * n + j] = kind == ADD
        if kind == REVERSE:
            q[j * n + i] = True
        out.append(q)
    return np.frombuffer(b"".join(out), dtype=bool).reshape(len(chs), n, n)


class OptPlanner(PredictingPlanner):
    """Local search around P*_{k-1} (see the module docstring). `urgency`: HEUR's urgency for
    `fallback="heur"` (None: the shipped MLP_urg)."""

    name = "opt"
    options = OPTIONS

    def __init__(self, config: PlannerConfig = PlannerConfig(), params: OptParams | None = None,
                 urgency: UrgencyFn | None = None) -> None:
        super().__init__(config)
        # without explicit params the sweep's planner constants decide the anytime rule and the fallback
        self.params = params if params is not None else self.params_of(config)
        self._heur = HeurPlanner(config, urgency) if self.params.fallback == "heur" else None
        self._memory: _Memory | None = None
        self._ms_per_candidate: float | None = None

    @staticmethod
    def params_of(config: PlannerConfig, options: frozenset[str] = frozenset()) -> OptParams:
        """OptParams from the planner constants (anytime rule, fallback) and the name's options."""
        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise ValueError(f"unknown opt option(s) {', '.join(unknown)} (known: {', '.join(OPTIONS)})")
        return OptParams(realtime=config.realtime, fallback=config.fallback,
                         budget_predictions=config.budget_predictions, **{o: True for o in options})

    @classmethod
    def with_options(cls, config: PlannerConfig, options: frozenset[str]) -> OptPlanner:
        return cls(config, cls.params_of(config, options))

    # --- candidates
    def candidates(self, problem: PlanningProblem, conf: np.ndarray,
                   committed: np.ndarray | None = None) -> Candidates:
        """The cycle's candidates (module docstring) on the problem's state (NC lists filled);
        `committed` (N, N): pairs put into every set (None: none)."""
        st = problem.state
        n = st.n
        prev = problem.previous
        base = np.zeros((n, n), dtype=bool) if prev is None or prev.n != n else prev.priority & conf
        rows = _rows(base)
        reach = _reach(rows)
        if any(r >> i & 1 for i, r in enumerate(reach)):  # a cycle (`has_cycle`)
            base = np.zeros((n, n), dtype=bool)
            rows, reach = [0] * n, [0] * n
        committed = np.zeros((n, n), dtype=bool) if committed is None else committed
        if committed.any():
            base = with_committed(base, committed)
            rows = _rows(base)
            reach = _reach(rows)
        cap, prm = self.config.candidate_cap, self.params
        arr = arrival_times(problem)
        fifo_first = order_by_urgency(problem, -arr, self.config.fifo_window) if prm.complete else None
        blocks: list[np.ndarray] = []  # every block of sets pushed
        picked: list[int] = []  # the row (over the blocks) of each candidate
        changes: list[Change | None] = []
        seen: dict[bytes, int] = {}  # set's bytes -> its index

        def push(sets: np.ndarray, chs: Sequence[Change | None]) -> list[int | None]:
            """Append each set (K, N, N) (completed, committed pairs in) unless it is there already
            or the cap is reached; the index of each (None: not added)."""
            if prm.complete:
                sets = np.stack([complete_set(p, fifo_first) for p in sets])
            sets = with_committed(sets, committed)
            at: list[int | None] = []
            flat, nn, row0 = sets.tobytes(), n * n, sum(len(b) for b in blocks)
            for r, ch in enumerate(chs):
                key = flat[r * nn:(r + 1) * nn]
                if key not in seen and len(picked) < cap:
                    seen[key] = len(picked)
                    picked.append(row0 + r)
                    changes.append(ch)
                at.append(seen.get(key))
            blocks.append(sets)
            return at

        heads = [base, np.zeros((n, n), dtype=bool)]
        if self._heur is not None:
            heads.append(self._heur.priority_set(problem))
        # combinations of the previous cycle's best single changes
        ranked = self._ranked_changes(problem)
        top = ranked[: prm.combo_top]
        combos: list[np.ndarray] = []
        groups = list(itertools.combinations(top, 2)) + ([tuple(top)] if len(top) > 2 else [])
        for group in groups:
            q: np.ndarray | None = base
            for ch in group:
                q = apply_change(q, ch) if q is not None and conf[ch[1], ch[2]] else None
            if q is not None:
                combos.append(q)
        if combos:
            heads += [q for q, bad in zip(combos, has_cycle(np.stack(combos))) if not bad]
        at = push(np.stack(heads), [None] * len(heads))
        empty_at = at[1]
        heur_at = at[2] if self._heur is not None else None
        # single changes: the previous ranking first, then by pair, as sets in blocks of what still fits
        singles = _single_changes(ranked, conf, committed, rows, reach, arr)
        while len(picked) < cap:
            block = list(itertools.islice(singles, cap - len(picked)))
            if not block:
                break
            push(_changed(base, block), block)
        sets = np.concatenate(blocks)[picked]
        return Candidates(sets, changes, empty_at, empty_at if prm.complete else None, heur_at)

    def _ranked_changes(self, problem: PlanningProblem) -> list[Change]:
        m, prev = self._memory, problem.previous
        if m is None or prev is None or prev.t != m.t or np.packbits(prev.priority).tobytes() != m.priority:
            return []
        return list(m.ranked)

    # --- the cycle
    @property
    def joinable(self) -> bool:
        return not self.params.realtime  # its realtime budget reads the clock

    def steps(self, problem: PlanningProblem) -> Steps:
        t0 = time.perf_counter()
        cfg, prm = self.config, self.params
        idx = problem.index
        st = replace(problem.state, nc=nc_lists(idx, problem.state))
        problem = replace(problem, state=st)
        n = st.n
        conf = conflicting_cavs(idx, st)
        if not conf.any():
            self._memory = None
            return Plan.empty(n, nc=st.nc)
        prev = problem.previous
        # pairs a CAV can no longer give up stay in every candidate (else it rejects the plan)
        committed = committed_pairs(idx, st, None if prev is None else prev.priority, problem.world.cav)
        c = self.candidates(problem, conf, committed)
        limit = min(cfg.candidate_cap, prm.budget_predictions or cfg.candidate_cap)  # predictions this cycle
        if prm.budget_predictions is not None and len(c) > prm.budget_predictions:
            if not prm.cut:
                self._memory = None
                return (yield from self._over_budget(problem, conf, c, None))
            c = _first(c, prm.budget_predictions)
        if prm.realtime and prm.cut and self._ms_per_candidate is not None:
            left = prm.budget * 1e3 - (time.perf_counter() - t0) * 1e3
            c = _first(c, max(2 if c.heur_at is None else c.heur_at + 1, int(0.8 * left / self._ms_per_candidate)))
        cand, changes = c.sets, c.changes
        t1 = time.perf_counter()
        pred = yield Ask(problem, cand, cfg, st)
        ms = (time.perf_counter() - t1) * 1e3 / len(cand)
        e = prm.ema
        self._ms_per_candidate = ms if self._ms_per_candidate is None else (1 - e) * self._ms_per_candidate + e * ms
        prev_order = None if prev is None else prev.order
        cost = plan_cost(pred, problem, cfg, prev_order)
        ok = pred.feasible
        b_n = len(cand)
        if prm.realtime and time.perf_counter() - t0 > prm.budget:
            self._memory = None
            return (yield from self._over_budget(problem, conf, c, pred))
        src = np.arange(b_n)  # row of each candidate's prediction in `preds[which[b]]`
        which = np.zeros(b_n, dtype=np.intp)
        preds = [pred]
        if prm.complete and not ok.all() and limit > b_n \
                and not (prm.realtime and time.perf_counter() - t0 > 0.5 * prm.budget):
            # pairs whose first vehicle is predicted not to leave the shared zone within the horizon
            # cannot be fulfilled and order nothing yet (FIFO's pruning): drop them, predict once more
            live = live_pair_zones(idx, st)
            zone = idx.rp_zone[st.route[:, None], st.route[None, :]]  # (N, N, Kp)
            ex = pred.zone_exit_t[:, np.arange(n)[:, None, None], zone]  # (B, N, N, Kp) exit of i
            late = np.any(live[None] & ~np.isfinite(ex), axis=-1) & cand & ~ok[:, None, None] & ~committed[None]
            redo = np.nonzero(late.any(axis=(1, 2)))[0][: limit - b_n]  # the most promising that fit
            if len(redo):
                cand = cand.copy()
                cand[redo] &= ~late[redo]
                pred2 = yield Ask(problem, cand[redo], cfg, st)
                cost = cost.copy()
                cost[redo] = plan_cost(pred2, problem, cfg, prev_order)
                ok = ok.copy()
                ok[redo] = pred2.feasible
                preds.append(pred2)
                which[redo], src[redo] = 1, np.arange(len(redo))
                b_n += len(redo)
        if not ok.any():
            self._memory = None
            z = np.zeros((n, n), dtype=bool)
            return Plan(priority=z, constraints=Constraints.empty(), nc=st.nc, order=z.copy(), predictions=b_n,
                        fallback=True)
        masked = np.where(ok, cost, np.inf)
        best = int(np.argmin(masked))  # first minimum: ties go to the more promising candidate
        ref = c.fifo_at
        if prm.fifo_margin > 0 and ref is not None and ref < len(masked) and np.isfinite(masked[ref]) \
                and masked[best] > masked[ref] - prm.fifo_margin:
            best = ref  # not clearly better than arrival order: keep arrival order (predictions are optimistic)
        p = cand[best]
        # rank the improving single changes for the next cycle's combinations
        cost_l = masked.tolist()
        ref_cost = cost_l[0] if math.isfinite(cost_l[0]) else math.inf
        sing = [(cost_l[b], b) for b, ch in enumerate(changes) if ch is not None and cost_l[b] < ref_cost]
        ranked = tuple(changes[b] for _, b in sorted(sing) if b != best)  # type: ignore[misc]
        self._memory = _Memory(t=problem.t, priority=np.packbits(p).tobytes(), ranked=ranked)
        pb, rb = preds[which[best]], int(src[best])
        cons = constraints_of(idx, st, p, pb, rb, problem.t)
        return Plan(priority=p.copy(), constraints=cons, nc=st.nc, order=pb.order[rb], predictions=b_n)

    def _over_budget(self, problem: PlanningProblem, conf: np.ndarray, c: Candidates, pred: Prediction | None) -> Steps:
        """The plan of a cycle over budget: the previous maneuver, or HEUR's set (predicted in the
        batch `pred`; by count, alone: one prediction, asked)."""
        st = problem.state
        n = st.n
        z = np.zeros((n, n), dtype=bool)
        b_n = 0 if pred is None else len(c)
        if self.params.fallback == "heur" and c.heur_at is not None:
            p = c.sets[c.heur_at]
            row = c.heur_at
            if pred is None:
                pred, row = (yield Ask(problem, p[None], self.config, st)), 0
                b_n = 1
            if pred.feasible[row]:
                cons = constraints_of(problem.index, st, p, pred, row, problem.t)
                return Plan(priority=p.copy(), constraints=cons, nc=st.nc, order=pred.order[row], predictions=b_n,
                            fallback=True)
        prev = problem.previous
        if self.params.fallback == "keep" and prev is not None and prev.n == n:
            p = prev.priority & conf
            pc = prev.constraints
            keep = (p | p.T)[pc.vehicle, pc.partner]
            cons = Constraints(pc.vehicle[keep], pc.zone[keep], pc.partner[keep], pc.s[keep], pc.t_min[keep],
                               pc.t_max[keep])
            return Plan(priority=p, constraints=cons, nc=st.nc, order=prev.order, predictions=b_n, fallback=True)
        return Plan(priority=z, constraints=Constraints.empty(), nc=st.nc, order=z.copy(), predictions=b_n,
                    fallback=True)


def _first(c: Candidates, k: int) -> Candidates:
    """The first k candidates (indices past k become None)."""
    at = [None if b is None or b >= k else b for b in (c.empty_at, c.fifo_at, c.heur_at)]
    return Candidates(c.sets[:k], c.changes[:k], *at)

