"""The edge of `coop`: run the app and turn every error into ONE line on stderr, exit code 2.

    coop: error: FILE: WHERE: WHAT        a file is to blame (CoopError with a path)
    coop: error: --OPTION: WHAT           an option value or a missing option
    coop: error: coop COMMAND: WHAT       the command line as a whole (an extra argument, no such command)

Option errors of typer/click (a number that is not one, a choice not in the list, a missing option)
get the same form instead of click's usage box.
"""

from __future__ import annotations

import re
import sys
from typing import Any

PREFIX = "coop: error: "
RANGE = re.compile(r"^'?(?P<value>.*?)'? is not in the range (?P<range>\S+?)\.?$")


def run_app(app: Any, args: list[str]) -> int:
    """Run the typer `app` on `args`; returns the exit code (printing one error line when it is 2)."""
    from coopcli.errors import CoopError

    try:
        rv = app(args=args, prog_name="coop", standalone_mode=False)
    except CoopError as e:
        return fail(str(e))
    except Exception as e:  # click's errors: classified here so that click is imported only by typer
        import typer

        if isinstance(e, typer.Abort):
            fail("aborted")
            return 1
        line = click_error_line(e)
        if line is None:
            raise
        if line == "":  # no arguments: the help text
            print(e.format_message(), file=sys.stderr)  # type: ignore[attr-defined]
            return 2
        return fail(line)
    return rv if isinstance(rv, int) else 0


def fail(line: str) -> int:
    print(PREFIX + " ".join(line.split()), file=sys.stderr)
    return 2


def click_error_line(e: Exception) -> str | None:
    """The one-line text of a click error (without the prefix); "" for the help shown when a command
    is called without arguments; None when `e` is not a click error."""
    try:
        from typer._click import exceptions as cx
    except ImportError:  # typer before 0.20 uses click itself
        from click import exceptions as cx  # type: ignore[no-redef]

    if isinstance(e, cx.NoArgsIsHelpError):
        return ""
    if isinstance(e, cx.MissingParameter):
        name = param_name(e.param, e.param_hint)
        what = "argument" if getattr(e.param, "param_type_name", "") == "argument" else "option"
        return f"{name}: missing (a required {what}; see {command_path(e)} --help)"
    if isinstance(e, cx.BadParameter):
        return f"{param_name(e.param, e.param_hint)}: {bad_value_text(e.message)}"
    if isinstance(e, cx.NoSuchOption):
        hint = f" (did you mean {', '.join(sorted(e.possibilities))}?)" if e.possibilities else ""
        return f"{e.option_name}: no such option of {command_path(e)}{hint}"
    if isinstance(e, cx.BadOptionUsage):
        return f"{e.option_name}: {sentence(e.message)}"
    if isinstance(e, cx.UsageError):
        return f"{command_path(e)}: {sentence(e.message)}"
    if isinstance(e, cx.ClickException):
        return sentence(e.format_message())
    return None


def param_name(param: Any, hint: Any) -> str:
    """'--dpi' for an option (its longest name), 'MAP' for an argument."""
    if hint is not None:
        names = [hint] if isinstance(hint, str) else list(hint)
        return " / ".join(n.strip("'\"") for n in names)
    if param is None:
        return "value"
    if getattr(param, "param_type_name", "") == "argument":
        return (param.metavar or param.name or "ARGUMENT").upper()
    return max(param.opts, key=len)


def command_path(e: Any) -> str:
    ctx = getattr(e, "ctx", None)
    return ctx.command_path if ctx is not None else "coop"


def bad_value_text(message: str) -> str:
    """A bad value's message as a clause: "must be greater than or equal to 1" (typer's pydantic
    wording "Input should be ..."), click's "'-3' is not in the range x>=1." as "must be >= 1, got -3"."""
    text = re.sub(r"^value error, ", "", message.strip(), flags=re.IGNORECASE)  # typer's pydantic wording
    text = re.sub(r"^input should be ", "must be ", text, flags=re.IGNORECASE)
    m = RANGE.match(text)
    if m is None:
        return sentence(text)
    lo, _, hi = m["range"].partition("x")
    if lo and hi:  # 0<=x<=1 -> in [0, 1]
        text = f"in {'[' if lo.endswith('<=') else '('}{lo.rstrip('<=')}, {hi.lstrip('<=')}{']' if hi.startswith('<=') else ')'}"
    else:  # x>=1 -> >= 1
        op = re.match(r"[<>]=?", hi)
        text = f"{op[0]} {hi[len(op[0]):]}" if op else m["range"]
    return f"must be {text}, got {m['value']}"


def sentence(message: str) -> str:
    """A click message as a clause: first letter lower case, no closing full stop."""
    text = " ".join(str(message).split()).rstrip(".")
    return text[:1].lower() + text[1:] if text[:2] != text[:2].upper() else text
