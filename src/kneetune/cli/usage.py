"""Usage errors (bad option values, unknown options or commands) as one line on stderr.

Typer reports a usage error in a box of six lines whose wording comes from
its validator.  :func:`usage_error_line` turns any of them into one line in
the style of :func:`kneetune.cli.common.fail`: it names the option, the value
given and what the option accepts, read from the option's declaration (its
type, ``Literal`` choices and ``min``/``max``), so every command gets it
without code of its own.  Used by :class:`OneLineErrorsGroup`, the class of
the ``kneetune`` application.
"""

from __future__ import annotations

import inspect
import math
import os
import sys
import typing
from collections.abc import Sequence
from enum import Enum
from pathlib import Path
from types import NoneType, UnionType
from typing import Any

import typer
from typer.core import TyperGroup
from typer.models import OptionInfo

from kneetune.cli.common import EXIT_USAGE, Interrupted, error_line
from kneetune.interrupts import EXIT_CTRL_C, EXIT_SIGTERM, interrupted_exit_code, stop_cause

EXIT_INTERRUPTED = EXIT_CTRL_C
#: the exit codes of a stopped command: Ctrl-C (130) and SIGTERM (143)
EXIT_STOPPED = (EXIT_CTRL_C, EXIT_SIGTERM)
INTERRUPTED_LINE = "stopped by Ctrl-C; files already written are complete and none is half-written"


def interrupted_line() -> str:
    """The generic line of a stopped command, naming what stopped it (Ctrl-C or SIGTERM)."""
    return INTERRUPTED_LINE.replace("Ctrl-C", stop_cause(), 1)


# -- what an option accepts, from its declaration ------------------------------------------------


def declaration(command: Any, name: str) -> tuple[Any, OptionInfo | None]:
    """The annotated type (Optional removed) and the OptionInfo of parameter ``name`` of ``command``."""
    callback = getattr(command, "callback", None)
    if callback is None:
        return None, None
    try:
        hints = typing.get_type_hints(inspect.unwrap(callback), include_extras=True)
    except (NameError, TypeError):
        return None, None
    hint = hints.get(name)
    info = None
    if typing.get_origin(hint) is typing.Annotated:
        args = typing.get_args(hint)
        hint = args[0]
        info = next((a for a in args[1:] if isinstance(a, OptionInfo)), None)
    if typing.get_origin(hint) in (typing.Union, UnionType):
        rest = [a for a in typing.get_args(hint) if a is not NoneType]
        hint = rest[0] if len(rest) == 1 else hint
    return hint, info


def _number(v: float) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _range(info: OptionInfo | None) -> tuple[float | None, float | None]:
    if info is None:
        return None, None
    return info.min, info.max


def _range_text(lo: float | None, hi: float | None) -> str:
    if lo is not None and hi is not None:
        return f" in [{_number(lo)}, {_number(hi)}]"
    if lo is not None:
        return f" >= {_number(lo)}"
    if hi is not None:
        return f" <= {_number(hi)}"
    return ""


def accepts(command: Any, name: str) -> str:
    """What option ``name`` of ``command`` accepts, in words (``"an integer in [1, 100000]"``)."""
    hint, info = declaration(command, name)
    lo, hi = _range(info)
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(str(a) for a in typing.get_args(hint))
    if isinstance(hint, type) and issubclass(hint, Enum):
        return "one of " + ", ".join(str(m.value) for m in hint)
    if hint is bool:
        return "no value (a flag)"
    if hint is int:
        return "an integer" + _range_text(lo, hi)
    if hint is float:
        return "a number" + _range_text(lo, hi)
    if isinstance(hint, type) and issubclass(hint, Path):
        return "a path"
    return "a value"


def _raw_value(args: Sequence[str], opts: Sequence[str]) -> str | None:
    """The value given on the command line for an option spelled as one of ``opts`` (last one wins)."""
    value = None
    for i, token in enumerate(args):
        for opt in opts:
            if token == opt and i + 1 < len(args):
                value = args[i + 1]
            elif token.startswith(opt + "="):
                value = token[len(opt) + 1:]
    return value


def _bad_value(command: Any, param: Any, value: str | None, message: str) -> str:
    opts = list(getattr(param, "opts", []) or [f"--{param.name}"])
    opt = max(opts, key=len)
    hint, info = declaration(command, param.name)
    what = accepts(command, param.name)
    shown = repr(value) if value is not None else "(missing)"
    if typing.get_origin(hint) is typing.Literal or (isinstance(hint, type) and issubclass(hint, Enum)):
        return f"{opt} {shown} is not {what}"
    if hint in (int, float) and value is not None:
        lo, hi = _range(info)
        kind = "an integer" if hint is int else "a number"
        try:
            number = int(value) if hint is int else float(value)
        except ValueError:
            return f"{opt} {shown} is not {kind}; expected {what}"
        if not math.isfinite(number):
            return f"{opt} {shown} is not a finite number; expected {what}"
        if (lo is not None and number < lo) or (hi is not None and number > hi):
            if lo is not None and hi is not None:
                return f"{opt} {value} is outside [{_number(lo)}, {_number(hi)}]"
            return f"{opt} {value} must be{_range_text(lo, hi)}"
        return f"{opt} {shown} is not {kind}; expected {what}"  # e.g. digits Python reads but typer does not
    reason = _sentence(message.split(": ", 1)[-1] if message.startswith("invalid value for") else message)
    return f"{opt} {shown} is not valid: {reason}; expected {what}"


def _sentence(text: str) -> str:
    """One line, starting lower case, without the final full stop."""
    line = " ".join(text.split())
    return line[:1].lower() + line[1:].rstrip(".")


def _options(command: Any) -> list[str]:
    out = []
    for p in getattr(command, "params", []):
        if getattr(p, "hidden", False) or not getattr(p, "opts", None):
            continue
        out.append(max(p.opts, key=len))
    return out


def _resolve(root: Any, args: Sequence[str]) -> tuple[Any, str]:
    """The (sub)command that ``args`` name, and its path (``"kneetune bench qp"``)."""
    command, path = root, "kneetune"
    for token in args:
        if token.startswith("-"):  # a group's own option (--version, --help)
            continue
        commands = getattr(command, "commands", None)
        if not commands or token not in commands:
            break
        command, path = commands[token], f"{path} {token}"
    return command, path


def _positionals(root: Any, command: Any, args: Sequence[str]) -> list[str]:
    """The positional arguments given to ``command``: the tokens after its name that are neither
    options nor the values of options that take one."""
    tokens = list(args)
    names = [token for token in tokens if not token.startswith("-")]
    _, path = _resolve(root, names)
    depth = len(path.split()) - 1
    # drop the sub-command names, then options and their values
    rest, seen = [], 0
    for token in tokens:
        if seen < depth and not token.startswith("-"):
            seen += 1
            continue
        rest.append(token)
    takes_value = {o for p in getattr(command, "params", []) if not getattr(p, "is_flag", False)
                   and getattr(p, "param_type_name", None) == "option" for o in getattr(p, "opts", [])}
    out, skip = [], False
    for token in rest:
        if skip:
            skip = False
        elif token.startswith("-"):
            skip = token in takes_value
        else:
            out.append(token)
    return out


def _bad_argument(command: Any, path: str, param: Any, given: list[str]) -> str:
    name = str(param.name).upper()
    what = accepts(command, param.name)
    arguments = [p for p in getattr(command, "params", []) if getattr(p, "param_type_name", None) == "argument"]
    index = next((i for i, p in enumerate(arguments) if p is param), 0)
    if index >= len(given):
        return f"missing {name}: {what} (see {path} --help)"
    return f"{name} {given[index]!r} is not {what}"


def usage_error_line(exc: typer.TyperException, root: Any, args: Sequence[str]) -> str:
    """One line for a usage error ``exc`` raised while parsing ``args`` (no ``kneetune: error:`` prefix)."""
    ctx = getattr(exc, "ctx", None)
    command = getattr(ctx, "command", None) if ctx is not None else None
    path = getattr(ctx, "command_path", None) if ctx is not None else None
    if command is None or path is None:
        command, path = _resolve(root, args)
    param = getattr(exc, "param", None)
    option_name = getattr(exc, "option_name", None)
    message = _sentence(exc.format_message())
    if param is not None and getattr(param, "param_type_name", None) == "argument":
        return _bad_argument(command, path, param, _positionals(root, command, args))
    if param is not None and getattr(param, "name", None):
        opts = list(getattr(param, "opts", []) or [])
        value = _raw_value(args, opts)
        if value is None:
            return f"{max(opts, key=len) if opts else param.name} needs a value: {accepts(command, param.name)}"
        return _bad_value(command, param, value, message)
    if hasattr(exc, "possibilities"):  # no such option
        possible = list(getattr(exc, "possibilities", None) or [])
        hint = f" (did you mean {' or '.join(sorted(possible))}?)" if possible else ""
        known = ", ".join(_options(command))
        return f"no such option {option_name}{hint}; {path} accepts {known}"
    if option_name:
        param = next((p for p in getattr(command, "params", []) if option_name in getattr(p, "opts", [])), None)
        if param is not None and "does not take a value" in message:
            return f"{option_name} takes no value (a flag)"
        if param is not None:
            return f"{option_name} needs a value: {accepts(command, param.name)}"
        return f"{option_name}: {message}"
    subcommands = getattr(command, "commands", None)
    if subcommands and message.startswith("no such command"):
        return f"{message}; {path} has {', '.join(sorted(subcommands))}"
    if message.startswith("got unexpected extra argument"):
        extra = message[message.rfind("(") + 1:message.rfind(")")] if "(" in message else ""
        arguments = [str(p.name).upper() for p in getattr(command, "params", [])
                     if getattr(p, "param_type_name", None) == "argument"]
        takes = f"{' '.join(arguments)} and options" if arguments else "options only"
        return f"unexpected argument {extra!r} for {path}, which takes {takes} (see {path} --help)"
    return f"{message} (see {path} --help)"


def _is_help_request(exc: typer.TyperException) -> bool:
    """A group called without a sub-command (click's ``NoArgsIsHelpError``): its help is the 'error'.

    Typer's rich help is printed to stdout when the exception is made; the
    plain one is its message.
    """
    return type(exc).__name__ == "NoArgsIsHelpError"


class OneLineErrorsGroup(TyperGroup):
    """The ``kneetune`` group: every usage error is one line on stderr with exit code 2.

    Also reached by ``typer.testing.CliRunner``, which calls :meth:`main`.  Ctrl-C
    prints one line (a command can raise :class:`~kneetune.cli.common.Interrupted`
    with its own) and exits with 130; SIGTERM, which the entry point turns into the
    same ``KeyboardInterrupt``, names itself and exits with 143.  Other exceptions are bugs: they keep
    their traceback.
    """

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        del complete_var, windows_expand_args  # no shell completion, POSIX shells expand globs
        argv = list(sys.argv[1:] if args is None else args)
        del prog_name  # messages always say "kneetune", also under CliRunner
        code = self.run(argv, "kneetune", **extra)
        if standalone_mode:
            sys.exit(code)
        return code

    def run(self, argv: list[str], prog_name: str, **extra: Any) -> int:
        """Parse and invoke; return the exit code."""
        try:
            with self.make_context(prog_name, argv, **extra) as ctx:
                self.invoke(ctx)
        except typer.Exit as exc:
            return exc.exit_code
        except Interrupted as exc:
            print(error_line(str(exc) or interrupted_line(), kind="interrupted"), file=sys.stderr)
            return interrupted_exit_code()
        except KeyboardInterrupt:
            print(error_line(interrupted_line(), kind="interrupted"), file=sys.stderr)
            return interrupted_exit_code()
        except typer.Abort:
            print(error_line("aborted", kind="interrupted"), file=sys.stderr)
            return interrupted_exit_code()
        except BrokenPipeError:  # `kneetune ... | head`: the reader left; say nothing more
            try:  # Python's final flush of stdout would fail again
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
                os.close(devnull)
            except (OSError, ValueError):
                pass
            return 1
        except typer.TyperException as exc:  # click's ClickException: usage errors
            if _is_help_request(exc):
                if exc.format_message().strip():
                    print(exc.format_message())
                return EXIT_USAGE
            print(error_line(usage_error_line(exc, self, argv)), file=sys.stderr)
            code = getattr(exc, "exit_code", EXIT_USAGE)
            return code if isinstance(code, int) and code != 1 else EXIT_USAGE
        return 0
