"""OPT: local search around the previous best set P*_{k-1}, all candidates in ONE batched prediction.

Candidates, in this order (the most promising first, so a cap or a time budget cuts the tail):
1. P*_{k-1} itself (restricted to the CAV pairs that still conflict; no previous plan: empty);
2. the empty set;
3. "complete": P*_{k-1} plus every missing conflicting pair oriented by arrival time (FIFO's
   rule and window), and, with `fallback="heur"`, HEUR's set;
4. combinations ("add two or more"): of the best single changes of the previous cycle's ranking
   (those cheaper than P*_{k-2} there, best first, at most `combo_top`), every two applied
   together to P*_{k-1} and all of them together;
5. single changes, first those the previous cycle ranked as improving (best first), then by pair
   in order of the later vehicle's arrival time (pairs that meet soonest first); per pair in the
   set: reverse it, remove it; per conflicting pair not in the set: add it with the earlier-
   arriving CAV first, then the other way round.
Every candidate is consistent: only conflicting CAV pairs, no pair in both orientations, acyclic
(single changes are checked against the transitive closure of P*_{k-1}, combinations with
`has_cycle`). Duplicates are dropped; at most `candidate_cap` sets are predicted.

Predictions with a collision or an unfulfilled pair are dropped (`Prediction.feasible`); of the rest
the lowest cost wins (`plan_cost`: weighted time loss + switching cost; ties: the earlier
candidate). None feasible: no maneuver this cycle (`fallback`).

`realtime=True`: the candidate list is cut to what the remaining budget allows (the measured
prediction time per candidate of earlier cycles), and a cycle that still overruns `budget` keeps
the previous maneuver (`fallback="keep"`) or sends HEUR's set from the same batch
(`fallback="heur"`); both are marked `fallback=True`.
"""

from __future__ import annotations

import itertools
import time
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
from coopcli.planning.planners import arrival_times, plan_cost, predict_sets
from coopcli.planning.problem import CYCLE_BUDGET, Constraints, Plan, Planner, PlannerConfig, PlanningProblem
from coopcli.planning.urgency import UrgencyFn
from coopcli.prediction.priority_sets import has_cycle
from coopcli.prediction.rollout import predict

FALLBACKS = ("keep", "heur")
ADD, REMOVE, REVERSE = "add", "remove", "reverse"
Change = tuple[str, int, int]  # (kind, i, j): add <i, j>; remove <i, j>; reverse <i, j> into <j, i>


@dataclass(frozen=True)
class OptParams:
    """OPT's own options (the shared constants are in PlannerConfig: candidate_cap, costs, horizon)."""

    realtime: bool = False  # cut candidates to the budget; an overrun keeps the previous maneuver / HEUR
    fallback: str = "keep"  # "keep" | "heur": what an overrun sends in realtime mode
    budget: float = CYCLE_BUDGET  # [s] wall-clock budget of a cycle
    combo_top: int = 4  # best single changes of the previous cycle that are combined
    ema: float = 0.3  # smoothing of the measured prediction time per candidate (realtime)
    fifo_margin: float = 0.0  # [s] another set must be predicted this much cheaper than the FIFO-ordered one
    complete: bool = True  # fill every candidate's unordered conflicting CAV pairs in arrival order
    # (FIFO's rule and window) and drop pairs whose first vehicle is predicted not to leave the zone
    # (docs/planners.md, "Completion": the CAVs' own yielding is not what the prediction assumes)

    def __post_init__(self) -> None:
        if self.fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {self.fallback!r}")
        if not self.budget > 0 or self.combo_top < 0 or not 0 < self.ema <= 1:
            raise ValueError("budget > 0, combo_top >= 0 and 0 < ema <= 1 needed")


@dataclass(frozen=True)
class _Memory:
    """What the next cycle reuses: the time and set of the plan returned, the improving changes ranked."""

    t: float
    priority: bytes
    ranked: tuple[Change, ...]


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


def _closure(p: np.ndarray) -> np.ndarray:
    """reach[i, j] (N, N) bool: a path of pairs leads from i to j (length >= 1)."""
    reach = p.astype(np.float64)
    for _ in range(max(int(np.ceil(np.log2(max(p.shape[0], 2)))), 1)):
        reach = np.minimum(reach + reach @ reach, 1.0)
    return reach > 0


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


class OptPlanner(Planner):
    """Local search around P*_{k-1} (see the module docstring). `urgency`: HEUR's urgency for
    `fallback="heur"` (None: the shipped MLP_urg)."""

    name = "opt"

    def __init__(self, config: PlannerConfig = PlannerConfig(), params: OptParams | None = None,
                 urgency: UrgencyFn | None = None) -> None:
        super().__init__(config)
        # without explicit params the sweep's planner constants decide realtime mode and the fallback
        params = params if params is not None else OptParams(realtime=config.realtime, fallback=config.fallback)
        self.params = params
        self._heur = HeurPlanner(config, urgency) if params.fallback == "heur" else None
        self._memory: _Memory | None = None
        self._fifo_at: int | None = None  # candidate index of the FIFO-ordered (completed empty) set
        self._ms_per_candidate: float | None = None

    # --- candidates
    def candidates(self, problem: PlanningProblem, conf: np.ndarray) -> tuple[np.ndarray, list[Change | None], int | None]:
        """(B, N, N) candidate sets (B <= candidate_cap), the single change each one is (None
        otherwise) and the index of HEUR's set (None if not among them)."""
        st = problem.state
        n = st.n
        prev = problem.previous
        base = np.zeros((n, n), dtype=bool) if prev is None or prev.n != n else prev.priority & conf
        if has_cycle(base[None])[0]:
            base = np.zeros((n, n), dtype=bool)
        cap = self.config.candidate_cap
        out: list[np.ndarray] = []
        changes: list[Change | None] = []
        seen: set[bytes] = set()

        arr = arrival_times(problem)
        fifo_first = order_by_urgency(problem, -arr, self.config.fifo_window)
        completing = self.params.complete

        raw_seen: set[bytes] = set()

        def push(p: np.ndarray | None, change: Change | None = None) -> bool:
            if p is None or len(out) >= cap:
                return False
            if completing:
                raw = np.packbits(p).tobytes()
                if raw in raw_seen:
                    return False
                raw_seen.add(raw)
                p = complete_set(p, fifo_first)
            key = np.packbits(p).tobytes()
            if key in seen:
                return False
            seen.add(key)
            out.append(p)
            changes.append(change)
            return True

        push(base)
        pushed = push(np.zeros((n, n), dtype=bool))
        self._fifo_at = None if not completing else len(out) - 1 if pushed else 0
        reach = _closure(base)
        # complete: every missing pair in arrival order (FIFO's window), skipping cycle-making ones
        first = order_by_urgency(problem, -arr, self.config.fifo_window) & ~(base | base.T)
        done, r_done = base.copy(), reach.copy()
        for i, j in zip(*np.nonzero(first)):
            if not r_done[j, i]:
                done[i, j] = True
                # everything reaching i (and i) now reaches j and everything j reaches
                src, dst = r_done[:, i].copy(), r_done[j].copy()
                src[i], dst[j] = True, True
                r_done |= src[:, None] & dst[None, :]
        push(done)
        heur_at = None
        if self._heur is not None:
            if push(self._heur.priority_set(problem)):
                heur_at = len(out) - 1
            else:  # already among them
                hs = self._heur.priority_set(problem)
                key = np.packbits(complete_set(hs, fifo_first) if completing else hs).tobytes()
                heur_at = next(b for b, p in enumerate(out) if np.packbits(p).tobytes() == key)
        # combinations of the previous cycle's best single changes
        ranked = self._ranked_changes(problem)
        top = ranked[: self.params.combo_top]
        combos: list[np.ndarray] = []
        groups = list(itertools.combinations(top, 2)) + ([tuple(top)] if len(top) > 2 else [])
        for group in groups:
            q: np.ndarray | None = base
            for ch in group:
                q = apply_change(q, ch) if q is not None and conf[ch[1], ch[2]] else None
            if q is not None:
                combos.append(q)
        if combos:
            cyc = has_cycle(np.stack(combos))
            for q, bad in zip(combos, cyc):
                if not bad:
                    push(q)
        # single changes: the previous ranking first, then by pair
        alt = (base.astype(np.int64) @ reach.astype(np.int64)) > 0  # alt[i, j]: i reaches j over >= 2 pairs

        def single(ch: Change) -> np.ndarray | None:
            kind, i, j = ch
            if not conf[i, j]:
                return None
            if kind == ADD and reach[j, i]:
                return None
            if kind == REVERSE and alt[i, j]:
                return None
            return apply_change(base, ch)

        for ch in ranked:
            push(single(ch), ch)
        iu, ju = np.nonzero(np.triu(conf, 1))
        key = np.maximum(arr[iu], arr[ju])
        for k in np.argsort(key, kind="stable"):
            if len(out) >= cap:
                break
            i, j = int(iu[k]), int(ju[k])
            if base[j, i]:
                i, j = j, i
            if base[i, j]:
                chs: list[Change] = [(REVERSE, i, j), (REMOVE, i, j)]
            else:
                a, b = (i, j) if (arr[i], i) <= (arr[j], j) else (j, i)
                chs = [(ADD, a, b), (ADD, b, a)]
            for ch in chs:
                push(single(ch), ch)
        return np.stack(out), changes, heur_at

    def _ranked_changes(self, problem: PlanningProblem) -> list[Change]:
        m, prev = self._memory, problem.previous
        if m is None or prev is None or prev.t != m.t or np.packbits(prev.priority).tobytes() != m.priority:
            return []
        return list(m.ranked)

    # --- the cycle
    def _plan(self, problem: PlanningProblem) -> Plan:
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
        cand, changes, heur_at = self.candidates(problem, conf)
        prev0 = problem.previous
        # pairs a CAV can no longer give up stay in every candidate (else it rejects the plan)
        committed = committed_pairs(idx, st, None if prev0 is None else prev0.priority, problem.world.cav)
        cand = with_committed(cand, committed)
        if prm.realtime and self._ms_per_candidate is not None:
            left = prm.budget * 1e3 - (time.perf_counter() - t0) * 1e3
            keep = max(2 if heur_at is None else heur_at + 1, int(0.8 * left / self._ms_per_candidate))
            cand, changes = cand[:keep], changes[:keep]
        prev = problem.previous
        t1 = time.perf_counter()
        pred = predict_sets(problem, cand, cfg, st)
        ms = (time.perf_counter() - t1) * 1e3 / len(cand)
        e = prm.ema
        self._ms_per_candidate = ms if self._ms_per_candidate is None else (1 - e) * self._ms_per_candidate + e * ms
        cost = plan_cost(pred, problem, cfg, None if prev is None else prev.order)
        ok = pred.feasible
        b_n = len(cand)
        if prm.realtime and time.perf_counter() - t0 > prm.budget:
            self._memory = None
            return self._overrun(problem, conf, pred, heur_at, b_n)
        src = np.zeros(b_n, dtype=np.intp)  # row of each candidate's prediction in `preds[which[b]]`
        which = np.zeros(b_n, dtype=np.intp)
        preds = [pred]
        if prm.complete and not ok.all() and not (prm.realtime and time.perf_counter() - t0 > 0.5 * prm.budget):
            # pairs whose first vehicle is predicted not to leave the shared zone within the horizon
            # cannot be fulfilled and order nothing yet (FIFO's pruning): drop them, predict once more
            live = live_pair_zones(idx, st)
            zone = idx.rp_zone[st.route[:, None], st.route[None, :]]  # (N, N, Kp)
            ex = pred.zone_exit_t[:, np.arange(n)[:, None, None], zone]  # (B, N, N, Kp) exit of i
            late = np.any(live[None] & ~np.isfinite(ex), axis=-1) & cand & ~ok[:, None, None] & ~committed[None]
            redo = np.nonzero(late.any(axis=(1, 2)))[0]
            if len(redo):
                cand = cand.copy()
                cand[redo] &= ~late[redo]
                pred2 = predict_sets(problem, cand[redo], cfg, st)
                cost = cost.copy()
                cost[redo] = plan_cost(pred2, problem, cfg, None if prev is None else prev.order)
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
        ref = self._fifo_at
        if prm.fifo_margin > 0 and ref is not None and ref < len(masked) and np.isfinite(masked[ref]) \
                and masked[best] > masked[ref] - prm.fifo_margin:
            best = ref  # not clearly better than arrival order: keep arrival order (predictions are optimistic)
        p = cand[best]
        # rank the improving single changes for the next cycle's combinations
        ref = masked[0] if np.isfinite(masked[0]) else np.inf
        sing = [(masked[b], b) for b, ch in enumerate(changes) if ch is not None and masked[b] < ref]
        ranked = tuple(changes[b] for _, b in sorted(sing) if b != best)  # type: ignore[misc]
        self._memory = _Memory(t=problem.t, priority=np.packbits(p).tobytes(), ranked=ranked)
        pb, rb = preds[which[best]], int(src[best]) if which[best] else best
        cons = constraints_of(idx, st, p, pb, rb, problem.t)
        return Plan(priority=p.copy(), constraints=cons, nc=st.nc, order=pb.order[rb], predictions=b_n)

    def _overrun(self, problem: PlanningProblem, conf: np.ndarray, pred, heur_at: int | None, b_n: int) -> Plan:
        """The plan of an overrun cycle (realtime): the previous maneuver, or HEUR's set."""
        st = problem.state
        n = st.n
        z = np.zeros((n, n), dtype=bool)
        if self.params.fallback == "heur" and heur_at is not None and pred.feasible[heur_at]:
            p = self._heur.priority_set(problem)  # type: ignore[union-attr]
            cons = constraints_of(problem.index, st, p, pred, heur_at, problem.t)
            return Plan(priority=p, constraints=cons, nc=st.nc, order=pred.order[heur_at], predictions=b_n,
                        fallback=True)
        prev = problem.previous
        if self.params.fallback == "keep" and prev is not None and prev.n == n:
            p = prev.priority & conf
            c = prev.constraints
            keep = (p | p.T)[c.vehicle, c.partner]
            cons = Constraints(c.vehicle[keep], c.zone[keep], c.partner[keep], c.s[keep], c.t_min[keep], c.t_max[keep])
            return Plan(priority=p, constraints=cons, nc=st.nc, order=prev.order, predictions=b_n, fallback=True)
        return Plan(priority=z, constraints=Constraints.empty(), nc=st.nc, order=z.copy(), predictions=b_n,
                    fallback=True)
