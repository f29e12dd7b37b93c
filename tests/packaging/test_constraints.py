"""The suite runs on the versions of constraints.txt (the Makefile installs with `pip install -c constraints.txt`):
an environment that drifted from it says which packages and how to refresh the file."""

from __future__ import annotations

import re
from importlib import metadata

from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.conftest import REPO

PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)$")


def pins() -> dict[str, str]:
    out = {}
    for n, line in enumerate((REPO / "constraints.txt").read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if line:
            m = PIN.match(line)
            assert m, f"constraints.txt:{n}: not NAME==VERSION: {line}"
            out[canonicalize_name(m[1])] = m[2]
    return out


def test_constraints_pin_the_stack_and_torch() -> None:
    p = pins()
    for name in ("numpy", "scipy", "pandas", "shapely", "numba", "lanelet2", "typer", "rich", "pytest", "setuptools", "pip"):
        assert name in p, name
    assert p["torch"] == "2.13.0"  # the Makefile's torch==2.13.0, without a local tag (+cpu) so any index matches
    assert "coopcli" not in p


def test_installed_versions_are_the_constraints() -> None:
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}
    drift = []
    for name, want in sorted(pins().items()):
        have = installed.get(name)
        # a local tag (torch 2.13.0+cpu) is the same release, as pip's == matching has it
        if have is None or Version(have).public != Version(want).public:
            drift.append(f"{name} {have or 'missing'} (constraints.txt: {want})")
    assert not drift, ("this environment is not the one constraints.txt records: " + "; ".join(drift)
                       + ". Run `make setup` to install the recorded versions, or `make constraints-from-venv` to record these.")
