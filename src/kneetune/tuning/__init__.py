"""Tuning: the per-phase learning problem, targets, noise and the trial protocol.

Data flow: subject + simulator -> :mod:`~kneetune.task.targets` (what to
reach) -> :mod:`~kneetune.task.initial` (where a trial starts) ->
:mod:`~kneetune.task.protocol` (one trial: walk, measure, reset, act) ->
:mod:`~kneetune.experiment.tune` (N trials, seeds, workers, resume) ->
:mod:`~kneetune.experiment.results` (Parquet + JSON).  Tuners live in
:mod:`kneetune.tuners` and never see the simulator.
"""
