"""The commands the reliability tests cover, found in the application itself.

Part 1 of issue 12 covered walk, subject, motion and the simulator and QP
benchmarks; part 2 the tuning commands (tune, demo, reproduce, bench tuners,
bench tuning).  Every leaf command is covered; ``PART2`` is empty.
"""

from __future__ import annotations

from typing import Any

from typer.main import get_command

from kneetune.cli.main import app

COVERED: tuple[tuple[str, ...], ...] = (
    (),
    ("walk",),
    ("subject", "show"),
    ("subject", "search"),
    ("subject", "ranges"),
    ("motion", "generate"),
    ("motion", "track"),
    ("bench", "walk"),
    ("bench", "engines"),
    ("bench", "qp"),
    ("bench", "all"),
    ("tune",),
    ("demo",),
    ("reproduce",),
    ("bench", "tuners"),
    ("bench", "tuning"),
)
PART2: tuple[tuple[str, ...], ...] = (
    ("leg", "run"), ("leg", "check"), ("bench", "leg"), ("motion", "sweep-theta"), ("pretrain",),
    ("bench", "tuning-engines"),
    ("data", "collect"), ("data", "validate"), ("bench", "pice-offline"),
)
"""Commands added on main after part 1 and not covered by issue 12 part 2."""

#: the positional arguments a covered command needs (valid values; a bad one is fuzzed too)
POSITIONAL: dict[tuple[str, ...], tuple[str, ...]] = {("reproduce",): ("fpi-table3",)}


def command(path: tuple[str, ...]) -> Any:
    """The click command object at ``path`` (``()``: the root group)."""
    cmd: Any = get_command(app)
    for name in path:
        cmd = cmd.commands[name]
    return cmd


def all_paths() -> set[tuple[str, ...]]:
    """Every leaf command of the application."""
    out: set[tuple[str, ...]] = set()

    def walk(cmd: Any, path: tuple[str, ...]) -> None:
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, (*path, name))
        else:
            out.add(path)

    walk(get_command(app), ())
    return out


def options(path: tuple[str, ...]) -> list[Any]:
    """The visible options of a command, ``--help`` excluded (positional arguments: :func:`arguments`)."""
    return [p for p in command(path).params if p.opts and not getattr(p, "hidden", False) and p.name != "help"
            and getattr(p, "param_type_name", "option") == "option"]


def arguments(path: tuple[str, ...]) -> list[Any]:
    """The positional arguments of a command."""
    return [p for p in command(path).params if getattr(p, "param_type_name", None) == "argument"]
