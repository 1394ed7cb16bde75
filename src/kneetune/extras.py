"""Optional packages: one import function whose error names the extra to install.

The base install (``pip install kneetune``) runs every default: MuJoCo walking,
motion generation with the VPCDNN and its quadprog baselines, tuning.  Other
engines and solvers come with an extra of ``pyproject.toml``::

    pip install 'kneetune[opensim]'   # the OpenSim engine, --export-osim
    pip install 'kneetune[qp]'        # daqp, clarabel, osqp, piqp (bench qp compares them)

A missing one raises :class:`MissingExtraError`, whose message is one line
naming what needs it and the command that installs it; the CLI prints it as
is and exits with code 2.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType


class MissingExtraError(ImportError, ValueError):
    """An optional package is not installed; the message names the extra that brings it.

    An ``ImportError`` (what a failed import is) and a ``ValueError`` (what
    the CLI reports as a one-line usage error).
    """


def install_hint(extra: str | None, package: str) -> str:
    """``pip install 'kneetune[EXTRA]'``, or ``pip install PACKAGE`` for one no extra provides."""
    return f"pip install 'kneetune[{extra}]'" if extra else f"pip install {package}"


def _message(module: str, extra: str | None, needed_for: str, reason: str | None) -> str:
    why = f" ({reason})" if reason and "No module named" not in reason else ""
    return f"{needed_for} needs the optional package {module!r}, which is not installed{why}: " + install_hint(
        extra, module
    )


def is_installed(module: str) -> bool:
    """Whether ``module`` can be imported, without importing it (fast; for checks before work)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(module: str, *, extra: str | None, needed_for: str) -> None:
    """Raise :class:`MissingExtraError` now if ``module`` is not installed (does not import it)."""
    if not is_installed(module):
        raise MissingExtraError(_message(module, extra, needed_for, None))


def import_optional(module: str, *, extra: str | None, needed_for: str) -> ModuleType:
    """``import module``, or :class:`MissingExtraError` naming ``extra`` and what needs it.

    ``needed_for`` completes "... needs the optional package": e.g. ``"the
    opensim backend"`` or ``"--export-osim"``.  An import that fails inside an
    installed package (a broken binary) is reported with its own reason.
    """
    from kneetune.interrupts import interrupts_deferred

    try:
        # a Ctrl-C or SIGTERM inside a binary module's initialisation would become ImportError
        # ("initialization failed") and be reported as a broken install: hold it until the import ends
        with interrupts_deferred():
            return importlib.import_module(module)
    except ImportError as exc:
        if is_installed(module):
            raise MissingExtraError(
                f"{needed_for}: the optional package {module!r} is installed but cannot be imported ({exc}); "
                f"reinstall it: {install_hint(extra, module)}"
            ) from exc
        raise MissingExtraError(_message(module, extra, needed_for, str(exc))) from exc
