"""The commands the reliability tests cover, found in the application itself.

Part 1 of issue 12 covers these; the tuning commands (tune, demo, bench
tuners, bench tuning, reproduce) join by moving them from ``PART2`` to
``COVERED`` once they meet the same guarantees.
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
)
PART2: tuple[tuple[str, ...], ...] = (
    ("tune",), ("demo",), ("reproduce",), ("bench", "tuners"), ("bench", "tuning"),
    ("leg", "run"), ("leg", "check"), ("bench", "leg"), ("motion", "sweep-theta"), ("pretrain",),
    ("rl", "train"), ("rl", "evaluate"),
)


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
    """The visible options of a command, ``--help`` excluded."""
    return [p for p in command(path).params if p.opts and not getattr(p, "hidden", False) and p.name != "help"]
