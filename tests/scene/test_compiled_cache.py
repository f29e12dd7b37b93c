"""numba's disk cache is keyed by every source a compiled kernel is built from (`coopcli.compiled`):
an edit to a module a kernel inlines (not only to the kernel's own file) gives a fresh cache."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import numba

import coopcli.compiled as compiled

PACKAGE = Path(compiled.__file__).resolve().parent


def _modules_using_numba() -> list[Path]:
    out = []
    for p in PACKAGE.rglob("*.py"):
        if p.name == "compiled.py":
            continue
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n == "numba" or n.startswith("numba.") for n in names):
                out.append(p)
                break
    return out


def _coop_imports(p: Path) -> set[str]:
    """The coopcli submodules p imports (first package level below coopcli)."""
    out = set()
    for node in ast.walk(ast.parse(p.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("coopcli."):
            out.add(node.module.split(".")[1])
    return out


def test_every_module_with_kernels_and_what_it_imports_is_in_the_key():
    users = _modules_using_numba()
    assert users  # the scan finds the kernels (kinematics' overloads at least)
    for p in users:
        rel = p.relative_to(PACKAGE).parts
        assert rel[0] in compiled.SOURCE_DIRS, p
        assert _coop_imports(p) <= set(compiled.SOURCE_DIRS) | {"compiled"}, (p, _coop_imports(p))


def test_kernels_take_njit_from_coopcli_compiled():
    for p in _modules_using_numba():
        text = p.read_text()
        assert "from numba import njit" not in text and "from numba import vectorize" not in text, p


def test_the_cache_folder_follows_the_sources(tmp_path, monkeypatch):
    assert numba.config.CACHE_DIR == str(compiled.cache_dir())
    copy = tmp_path / "coopcli"
    for d in compiled.SOURCE_DIRS:
        shutil.copytree(PACKAGE / d, copy / d, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(compiled, "PACKAGE", copy)
    key = compiled.source_key()
    assert key == compiled.source_key() and len(key) == 16
    idm = copy / "models" / "idm.py"
    idm.write_text(idm.read_text() + "\n# an edit a kernel inlines\n")
    assert compiled.source_key() != key
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nc"))
    assert compiled.cache_dir() == tmp_path / "nc" / f"numba-{compiled.source_key()}"
