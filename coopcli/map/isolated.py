"""Run a call that may crash the whole process (a C++ library meeting a faulty file) in a child.

`call_isolated(fn, *args)` forks, runs `fn(*args)` in the child and sends its result (or the
`CoopError` it raised) back through a pipe. A child that dies without answering (a segmentation
fault, an abort) becomes `ChildCrashed` in the caller, which turns it into a one-line error. The
result must pickle. Where `fork` does not exist the call runs in-process.
"""

from __future__ import annotations

import multiprocessing
import signal
import traceback
from collections.abc import Callable
from typing import TypeVar

from coopcli.errors import CoopError

T = TypeVar("T")


class ChildCrashed(Exception):
    """The isolated call ended its process without an answer; `str()` says how (signal or exit code)."""


def _child(conn, fn: Callable, args: tuple) -> None:
    try:
        answer = ("ok", fn(*args))
    except CoopError as e:
        answer = ("coop", (type(e), e.message, e.path, e.where))
    except Exception:  # noqa: BLE001 - a bug: the caller re-raises it with the child's traceback
        answer = ("bug", traceback.format_exc())
    conn.send(answer)
    conn.close()


def _how(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            sig = signal.Signals(-exitcode)
        except ValueError:
            return f"signal {-exitcode}"
        names = {signal.SIGSEGV: "segmentation fault", signal.SIGABRT: "abort", signal.SIGBUS: "bus error", signal.SIGKILL: "killed"}
        return f"a {names.get(sig, sig.name)} ({sig.name})"
    return f"exit code {exitcode}"


def call_isolated(fn: Callable[..., T], *args) -> T:
    """`fn(*args)`, run in a forked child process (in-process where fork is unavailable).

    Re-raises the child's CoopError; raises ChildCrashed if the child died without answering and
    RuntimeError (with the child's traceback) for any other exception in it.
    """
    if "fork" not in multiprocessing.get_all_start_methods():
        return fn(*args)
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
    proc.start()
    send.close()
    try:
        kind, value = receive.recv()
    except EOFError:
        proc.join()
        raise ChildCrashed(_how(proc.exitcode)) from None
    finally:
        receive.close()
    proc.join()
    if kind == "ok":
        return value
    if kind == "coop":
        cls, message, path, where = value
        raise cls(message, path=path, where=where)
    raise RuntimeError(f"isolated call failed:\n{value}")
