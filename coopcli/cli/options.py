"""The option vocabulary every command shares, and the checks that run before any heavy import.

    --map MAP          a scenario map JSON; repeatable, globs allowed ('maps/*.json')
    -o, --output PATH  what the command writes
    --models DIR       a models folder holding gap/ and acc/ (MLP_gap, MLP_acc)
    --seed, --seeds    the same option under both names
    --jobs N           parallel workers, -1: all cores (DEFAULT_JOBS)
    --force            overwrite an existing output

Only typer, the standard library and light coopcli modules are imported here.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path

import typer

from coopcli.errors import CoopError, OutputExistsError, UsageError

DEFAULT_JOBS = -1  # all cores


def output_option(help: str) -> typer.models.OptionInfo:
    return typer.Option("-o", "--output", help=help)


def force_option(help: str = "overwrite an existing output") -> typer.models.OptionInfo:
    return typer.Option("--force", help=help)


def maps_option(help: str = "scenario map JSON; repeatable, globs allowed ('maps/*.json')") -> typer.models.OptionInfo:
    return typer.Option("--map", help=help, metavar="MAP")


def models_option(help: str) -> typer.models.OptionInfo:
    return typer.Option("--models", help=help, metavar="DIR")


def seed_option(help: str) -> typer.models.OptionInfo:
    return typer.Option("--seed", "--seeds", help=help)


def jobs_option(help: str = "parallel runs (-1: all cores)") -> typer.models.OptionInfo:
    return typer.Option("--jobs", help=help, callback=_check_jobs)


def _check_jobs(value: int) -> int:
    if value == 0 or value < -1:
        raise typer.BadParameter(f"must be a positive number or -1 (all cores), got {value}")
    return value


def pair(value: str | None, name: str) -> tuple[float, float] | None:
    """Parse "A,B" into two floats; UsageError naming the option otherwise."""
    if value is None:
        return None
    parts = value.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"expected two numbers as A,B, got '{value}'", where=name) from None


def check_output(path: Path, force: bool) -> None:
    """Refuse to overwrite an existing output without --force."""
    if path.exists() and not force:
        raise OutputExistsError("already exists; pass --force to overwrite", path=str(path))


def check_inputs(paths: Sequence[Path], what: str = "file") -> None:
    """Every input exists (before the command loads anything heavy); UsageError naming the first that does not."""
    for p in paths:
        if not p.exists():
            raise UsageError(f"{what} not found (no such file or folder)", path=str(p))


def map_paths(values: Sequence[str] | None, option: str = "--map") -> list[Path]:
    """The scenario maps of repeatable `--map` values: paths and glob patterns (sorted matches), each
    once; a pattern matching nothing or a missing file is an error."""
    from coopcli.experiments.spec import expand_map_globs

    if not values:
        raise UsageError("give at least one map", where=option)
    return [Path(p) for p in expand_map_globs(list(values))]


def one_map(values: Sequence[str] | None, option: str = "--map") -> Path:
    """The one scenario map of a command that takes one (a glob must match exactly one file)."""
    paths = map_paths(values, option)
    if len(paths) != 1:
        raise UsageError(f"takes one map, got {len(paths)}: {', '.join(str(p) for p in paths[:4])}"
                         + (", ..." if len(paths) > 4 else ""), where=option)
    return paths[0]


def inputs_of(positional: Sequence[Path] | None, option: Sequence[Path] | None, name: str, option_name: str) -> list[Path]:
    """Inputs given as arguments and/or by a repeatable option (e.g. TRACKS and --tracks), in that order."""
    out = [*(positional or []), *(option or [])]
    if not out:
        raise UsageError(f"give the {name} as arguments or with {option_name} (repeatable)", where=option_name)
    return out


@contextlib.contextmanager
def naming(paths: Sequence[Path]) -> Iterator[None]:
    """A CoopError of the block that names no file is given `paths` (the command's inputs) as its file."""
    try:
        yield
    except CoopError as e:
        if e.path is None and paths:
            e.path = ", ".join(str(p) for p in paths)
        raise
