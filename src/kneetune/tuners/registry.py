"""The tuner registry: every tuner is one module that exports a :class:`TunerSpec`.

Like Gymnasium's environment registry, entries are names bound to an entry
point (``"module:ATTRIBUTE"``) imported lazily on first use, so the
registry itself imports no tuner.  A spec carries the tuner's config
dataclass (the TOML table ``[<name>]`` of an experiment config), its
builder, the artefacts saved with each trial (FPI's value functions, a
learnt model, ...), the stage-cost weights of its paper, the variants the
benchmark times, its rows in the paper tables and its offline training.
Config, experiment, benchmark, tables and CLI look tuners up here and never
switch on their names.

Adding a tuner (docs/architecture.md, "Adding a tuner"): write one module with
a frozen config dataclass, a builder ``(config, BuildContext) -> Tuner`` and a
``SPEC = TunerSpec(...)``, and add one line to :data:`ENTRY_POINTS`; another
package declares ``NAME = "package.module:SPEC"`` in the entry-point group
``kneetune.tuners`` (or calls :func:`register`).  :mod:`kneetune.validate` checks a
config's fields (ValueError naming the field, its value and its range).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar, cast

import numpy as np

from kneetune.tuners.base import Tuner

if TYPE_CHECKING:
    from kneetune.impedance import Impedance
    from kneetune.sim.simulator import Simulator
    from kneetune.task.cost import StageCost
    from kneetune.task.problem import TuningProblem

C = TypeVar("C")


@dataclass(frozen=True)
class BuildContext:
    """What a builder may use to make a tuner for one trial."""

    problem: TuningProblem
    """The trial's learning problem (scaled units, bounds, stage cost)."""
    rng: np.random.Generator
    """The trial's tuner-initialisation stream (exploration has its own, passed to ``act``)."""
    simulator: Simulator | None = None
    """Only for references that measure the subject (the oracle); a tuner must not use it."""
    cache: dict[str, Any] = field(default_factory=dict)
    """Per-process cache shared by the trials of one experiment (e.g. measured Jacobians)."""
    initial: Impedance | None = None
    """The trial's initial impedance (the setting the leg starts from; a leg knows it), if known:
    black-box optimisers centre their search box on it."""


def _no_artefacts(tuner: Tuner) -> dict[str, Any]:
    del tuner
    return {}


def _as_given(config: Any, stage_cost: StageCost) -> Any:
    del stage_cost
    return config


def _no_inputs(config: Any) -> None:
    del config


@dataclass(frozen=True)
class PretrainRequest:
    """What ``kneetune pretrain`` asks of a tuner's ``pretrain`` hook (each hook uses what it needs)."""

    out: str
    """The artefact file to write (JSON; written atomically)."""
    data_files: tuple[str, ...] = ()
    """Offline datasets (``kneetune data collect`` Parquet files), for tuners that learn from data."""
    population: int | None = None
    """Number of simulated subjects, for tuners that learn a prior over people."""
    seed: int = 0
    subject: str = "tutorial"
    mass_kg: float | None = None
    height_m: float | None = None
    backend: str = "mujoco"
    experiment: Any = None
    """The base :class:`~kneetune.experiment.config.ExperimentConfig` (protocol, bounds, step...)."""


@dataclass(frozen=True)
class TableRow:
    """A row a tuner adds to a paper table beside its standard rows (the table module runs it)."""

    table: str
    """The table (``kneetune reproduce NAME``)."""
    key: str
    """The row's directory name and id."""
    noise: str
    """The noise condition."""
    label: str
    """What the table prints in the tuner column."""
    overrides: Callable[[Any], Any]
    """The row's experiment config from the table's (an ``ExperimentConfig`` -> ``ExperimentConfig``)."""


@dataclass(frozen=True)
class CliOption:
    """A ``kneetune tune`` option that sets a field of the tuner's config."""

    flag: str
    """The option (``--fpi-mode``)."""
    field: str
    """The config field it sets (``mode``)."""
    value: Callable[[Any], Any] = str
    """The field's value from the option's (a path becomes its text by default)."""


@dataclass(frozen=True)
class TunerSpec(Generic[C]):
    """A registered tuner."""

    name: str
    summary: str
    config_type: type[C]
    build: Callable[[C, BuildContext], Tuner]
    artefacts: Callable[[Tuner], dict[str, Any]] = _no_artefacts
    """Named JSON-able artefacts of a finished trial, each written as
    ``trials/trial_NNNN_<name>.json`` (FPI: ``value``, the supplemental value)."""
    check_inputs: Callable[[C], None] = _no_inputs
    """Read and validate the files the config names (FPI: the supplemental value), before
    any simulation; ValueError naming the file."""
    resolve: Callable[[C, StageCost], C] = _as_given
    """The config with its ``"auto"`` settings made explicit for an experiment's stage cost
    (FPI: ``curvature_floor``); the builder uses it, and a run records it as its identity."""
    r_x: tuple[float, float] = (1.0, 1.0)
    """Stage-cost state weights of the tuner's paper."""
    r_u: tuple[float, float, float] = (0.1, 0.2, 0.1)
    """Stage-cost action weights of the tuner's paper."""
    reference: bool = False
    """A reference (uses privileged knowledge), not a tuner."""
    cli_options: tuple[CliOption, ...] = ()
    """Options of ``kneetune tune`` that set fields of this tuner's config (FPI: ``--fpi-mode``)."""
    bench: tuple[tuple[str, Callable[[C], C]], ...] = ()
    """The variants ``kneetune bench tuners`` times: (label, config from the default config)."""
    tables: tuple[str, ...] = ()
    """Paper tables with the tuner's standard rows (``fpi-table3``: one per noise condition and a
    joint-rule row); the tables iterate the registry for them."""
    table_rows: tuple[TableRow, ...] = ()
    """Further rows of the tuner in paper tables (dHDP's adaptive action in ``fpi-table3``)."""
    pretrain: Callable[[C, PretrainRequest], dict[str, Any]] | str | None = None
    """Offline training before any online cycle (``kneetune pretrain --tuner NAME``): writes
    ``request.out`` and returns the JSON summary the command prints; None: not offered.  A
    ``"module:function"`` names a pipeline of a higher layer, imported when it is called: a
    pipeline that runs experiments (Newton's population prior) lives in :mod:`kneetune.experiment`,
    which the tuners' layer does not import."""

    def pretrain_hook(self) -> Callable[[C, PretrainRequest], dict[str, Any]] | None:
        """The offline-training callable (:attr:`pretrain`, imported if it is named), or None."""
        if isinstance(self.pretrain, str):
            module, _, attr = self.pretrain.partition(":")
            hook = getattr(importlib.import_module(module), attr)
            if not callable(hook):
                raise TypeError(f"tuner {self.name!r}: pretrain {self.pretrain!r} is not callable")
            return cast("Callable[[C, PretrainRequest], dict[str, Any]]", hook)
        return self.pretrain

    def default_config(self) -> C:
        return self.config_type()

    def config_label(self, config: C) -> str:
        """A short label of the config for tables (the spec's name by default)."""
        label = getattr(config, "label", None)
        return str(label()) if callable(label) else self.name





#: name -> "module:attribute" of its spec (imported lazily)
ENTRY_POINTS: dict[str, str] = {
    "fpi": "kneetune.tuners.fpi:SPEC",
    "dhdp": "kneetune.tuners.dhdp:SPEC",
    "oracle": "kneetune.tuners.oracle:SPEC",
    "pice": "kneetune.tuners.pice:SPEC",
    "gpi": "kneetune.tuners.gpi:SPEC",
    "nfqca": "kneetune.tuners.nfqca:SPEC",
    "newton": "kneetune.tuners.newton:SPEC",
    "cmaes": "kneetune.tuners.cmaes:SPEC",
    "bo": "kneetune.tuners.bo:SPEC",
}

_LOADED: dict[str, TunerSpec[Any]] = {}


#: the entry-point group through which installed packages add tuners (``name = "package.module:SPEC"``)
GROUP = "kneetune.tuners"
_DISCOVERED: list[bool] = []


def _discover() -> None:
    """Add the tuners of installed distributions (entry-point group :data:`GROUP`) once; a name
    kneetune already has keeps its own entry point."""
    if _DISCOVERED:
        return
    _DISCOVERED.append(True)
    for ep in importlib.metadata.entry_points(group=GROUP):
        ENTRY_POINTS.setdefault(ep.name, ep.value)


def register(name: str, entry_point: str) -> None:
    """Add a tuner under ``name`` (ValueError if the name is taken)."""
    _discover()
    if name in ENTRY_POINTS:
        raise ValueError(f"tuner {name!r} is already registered ({ENTRY_POINTS[name]})")
    ENTRY_POINTS[name] = entry_point


def names() -> tuple[str, ...]:
    """Registered tuner names, in registration order (kneetune's, then installed packages')."""
    _discover()
    return tuple(ENTRY_POINTS)


def get(name: str) -> TunerSpec[Any]:
    """The spec of ``name``; ValueError naming the registered tuners otherwise.  A tuner is known
    by the name it is registered under (its entry point's name), whatever its spec calls it."""
    _discover()
    if name not in ENTRY_POINTS:
        raise ValueError(f"tuner {name!r} is not one of {', '.join(ENTRY_POINTS)}")
    if name not in _LOADED:
        module, _, attr = ENTRY_POINTS[name].partition(":")
        spec = getattr(importlib.import_module(module), attr)
        if not isinstance(spec, TunerSpec):
            raise TypeError(f"entry point {ENTRY_POINTS[name]!r} of tuner {name!r} is not a TunerSpec")
        if spec.name != name:
            spec = dataclasses.replace(spec, name=name)
        if not dataclasses.is_dataclass(spec.config_type):
            raise TypeError(f"tuner {name!r}: config_type must be a dataclass")
        _LOADED[name] = spec
    return _LOADED[name]
