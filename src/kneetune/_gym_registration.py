"""Register ``kneetune/ImpedanceTuning-v0`` with Gymnasium once kneetune is imported, cheaply.

Importing Gymnasium costs about 0.2 s, which ``import kneetune`` (and so
every CLI call) should not pay.  So: if Gymnasium is already imported, the
environment is registered at once (by entry point: nothing of the tuning
layer is imported); otherwise a one-shot import hook registers it right
after Gymnasium's own import completes.  Without Gymnasium installed
(``kneetune[rl]``) nothing happens.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from importlib.abc import Loader
    from importlib.machinery import ModuleSpec

ENV_ID = "kneetune/ImpedanceTuning-v0"
ENTRY_POINT = "kneetune.rl.gym_env:ImpedanceTuningEnv"


def register_now() -> None:
    """Register the environment id (idempotent); Gymnasium must be importable."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


class _Loader:
    """Gymnasium's own loader, registering the environment after the module ran."""

    def __init__(self, inner: Loader) -> None:
        self._inner = inner

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self._inner.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._inner.exec_module(module)
        register_now()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


class _Hook:
    """A one-shot meta path finder for ``gymnasium`` (duck-typed: importlib.abc is costly to import)."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)  # one shot: find the real spec with the other finders
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)  # type: ignore[assignment]
        return spec


def install() -> None:
    """Register now if Gymnasium is loaded, else when it is imported (if it is installed)."""
    if "gymnasium" in sys.modules:
        register_now()
    elif importlib.util.find_spec("gymnasium") is not None and not any(isinstance(f, _Hook) for f in sys.meta_path):
        sys.meta_path.insert(0, _Hook())
