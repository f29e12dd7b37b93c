"""Each vehicle formula exists once (issue 16): IDM, the gap rule, the earliest arrival and the MLP
forward pass in coopcli/models and coopcli/scene, ballistic integration and the leader search in
coopcli/scene, the rectangle test in coopcli/geometry. A scan of the product code (coopcli, bench, datasets, examples;
comments and strings left out) for the formulas' shapes and for functions named like them.

The shapes are the ones the removed copies had (IDM's 2 sqrt(a b) or 0.5 / sqrt(a b) and its (v / v0) ** 4, the
ballistic v + v' and v + a dt, the separating-axis projection |dx * c|, the gap rule's
(t_reach + t) * v, a position carried into another route's frame with sh_off / l_off). A rewrite
with other names can slip through: this catches a copy pasted or written in the usual way, and a
reviewer greps the same patterns. KNOWN lists the copies that remain, each with its reason; a
copy that goes away must leave the list (the test says so)."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCANNED = ("coopcli", "bench", "datasets", "examples")
HOMES = ("coopcli/scene/", "coopcli/models/", "coopcli/geometry/")

SHAPES = {
    "idm": re.compile(r"2(\.0)?\s*\*\s*(np\.|math\.|torch\.)?sqrt\(\s*[\w.\[\]]+\s*\*\s*[\w.\[\]]+\s*\)"
                      r"|\d\s*/\s*(np\.|math\.)?sqrt\(\s*[\w.]+\s*\*\s*[\w.]+\s*\)|\)\s*\*\*\s*(4(\.0)?|DELTA|\w*delta)\b"),
    "ballistic": re.compile(r"\bv\w*\s*\+\s*v_new\w*|\bv_new\w*\s*\+\s*v\w*|\bv\w*\s*\+\s*(\w+\.)?a\w*\s*\*\s*dt\w*\b"),
    "rectangle overlap": re.compile(r"abs\(\s*-?\s*dx\s*\*"),
    "gap rule": re.compile(r"\(\s*\w*t_reach\w*\s*\+\s*\w+\s*\)\s*\*"),
    "leader search": re.compile(r"\+\s*[\w.]*\b(sh_off|l_off)\b"),
}
# functions defined with the names of the scene / models formulas (compiling the home function under
# its own name, `_separated = njit(...)(separated)`, is calling it, not a copy)
NAMES = re.compile(r"^_?(idm(_acc\w*)?|ballistic\w*|rule_accepts|reach_time|earliest_(time|arrival)\w*|separated"
                   r"|leader(s|_index)?|\w*_leader\w*|lead_gap|\w*tanh\w*|mlp\d+\w*)$")

KNOWN = {
    ("ballistic", "coopcli/training/rollout_acc.py"): "torch: the differentiable rollout of MLP_acc training "
                                                      "needs the integration on autograd tensors",
}


def _code(src: str) -> str:
    """The source without comments and string literals (docstrings quote the formulas)."""
    toks = [t for t in tokenize.generate_tokens(io.StringIO(src).readline)
            if t.type not in (tokenize.COMMENT, tokenize.STRING)]
    return tokenize.untokenize(toks)


def _shapes(src: str) -> set[str]:
    code = _code(src)
    return {k for k, pat in SHAPES.items() if pat.search(code)}


def _names(src: str) -> set[str]:
    """Names of the functions defined in src that are named like a scene / models formula."""
    return {n.name for n in ast.walk(ast.parse(src))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and NAMES.match(n.name)}


def _product_files():
    for d in SCANNED:
        for p in sorted((REPO / d).rglob("*.py")):
            rel = p.relative_to(REPO).as_posix()
            if not rel.startswith(HOMES):
                yield rel, p.read_text()


def test_no_vehicle_formula_is_written_outside_its_home():
    found = {(k, rel) for rel, src in _product_files() for k in _shapes(src)}
    new = sorted(found - KNOWN.keys())
    assert not new, f"a vehicle formula written again (call coopcli.scene / models / geometry instead): {new}"
    gone = sorted(KNOWN.keys() - found)
    assert not gone, f"these copies are gone: remove them from KNOWN: {gone}"


def test_no_function_is_named_like_a_scene_formula_outside_its_home():
    named = sorted((rel, n) for rel, src in _product_files() for n in _names(src))
    assert not named, f"functions named like the scene / models formulas outside their homes: {named}"


def test_the_scan_finds_the_copies_that_were_removed():
    # the sample maker's former vehicle step and the simulator's former HDV IDM, the env's former
    # leader search, the SUMO shield's former rectangle test (as they were written)
    old_samples = """
s_star = S_MIN + ego.v * T_HEAD + ego.v * (ego.v - v_lead) / (2 * np.sqrt(A_MAX * B_COMF))
acc = A_MAX * (1 - (ego.v / max(v_des, 0.1)) ** DELTA - (max(s_star, 0.0) / max(gap, 0.1)) ** 2)
ego.v = max(0.0, ego.v + ego.a * dt)
"""
    old_hdv = "s_star = np.maximum(v * (T + (v - v_lead) / (2.0 * np.sqrt(a * b))), 0.0) + s0\n"
    old_env = "sj = s[inter.l_j]\npos = sj + inter.l_off\n\ndef _leader_index(sim):\n    pass\n"
    old_shield = "hit &= np.abs(dx * ux + dy * uy) <= ra + rb\n"
    # the features kernel's former IDM factor, leader gap, integration, tanh and MLP (prediction/rollout_numba.py)
    old_kernel = """
acc_p = np.array([p.a, p.b, p.T, p.s0, p.delta, p.b_max, p.stop_margin, 0.5 / np.sqrt(p.a * p.b)])
pos = sj + l_off[ll, i]
v_new = a * dt32
v_new = v_new + v_i
def _tanh(x):
    pass
def _mlp2(x, w0, b0, w1, b1, w2, b2, h1, h2):
    pass
"""
    assert _shapes(old_samples) == {"idm", "ballistic"}
    assert _shapes(old_hdv) == {"idm"}
    assert _shapes(old_env) == {"leader search"} and _names(old_env) == {"_leader_index"}
    assert _shapes(old_shield) == {"rectangle overlap"}
    assert _shapes(old_kernel) == {"idm", "leader search", "ballistic"} and _names(old_kernel) == {"_tanh", "_mlp2"}
    assert _shapes("x = v_last * dt + hl\nv = v0 + a_max\n") == set()  # no false alarm on look-aheads
