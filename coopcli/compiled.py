"""numba for coop's compiled kernels, with its disk cache keyed by the sources they are built from.

Why: numba's cache (`cache=True`) checks only the file that defines a kernel, but our kernels inline
functions and constants of other modules (THE step inlines `models.idm`, `scene.cav`, ...; the
predictor's roll inlines the step). After a change to one of those alone (a `git pull`, an edit), numba
would load the old machine code and run the old formula, silently. So the cache lives in a folder
named by a hash of every source in `SOURCE_DIRS` (`cache_dir()`): other sources, other folder, one
compile. The folder is under $NUMBA_CACHE_DIR when set, else the user's cache ($XDG_CACHE_HOME or
~/.cache, `coop/numba-KEY`). Import `njit` / `vectorize` from here (before any kernel is defined).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import njit, vectorize  # noqa: F401 (re-exported: the kernels' decorators)

PACKAGE = Path(__file__).resolve().parent
# every package whose code or constants compiled kernels are built from (tests/scene/test_one_formula.py
# checks that every module using numba, and every coop module those import, lies in one of them)
SOURCE_DIRS = ("geometry", "models", "scene", "prediction", "simulation")


def source_key() -> str:
    """16 hex digits of the SHA-256 over the .py files of SOURCE_DIRS (relative path and content)."""
    h = hashlib.sha256()
    for d in SOURCE_DIRS:
        for p in sorted((PACKAGE / d).rglob("*.py")):
            h.update(p.relative_to(PACKAGE).as_posix().encode() + b"\0")
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The folder numba caches coop's kernels in (see the module docstring)."""
    base = os.environ.get("NUMBA_CACHE_DIR")
    root = Path(base) if base else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "coop"
    return root / f"numba-{source_key()}"


# numba reads config.CACHE_DIR when a kernel is defined (its cache locator), not only at import
numba.config.CACHE_DIR = str(cache_dir())
