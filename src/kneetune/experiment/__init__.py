"""Experiments: what runs tuners on the task and keeps the results.

:mod:`~kneetune.experiment.config` (one TOML: subject, protocol, tuner) ->
:mod:`~kneetune.experiment.tune` (N trials, seeds, workers, resume) and
:mod:`~kneetune.experiment.track` (tracking the intact knee) ->
:mod:`~kneetune.experiment.results` (Parquet + JSON per trial).  Offline
datasets (:mod:`~kneetune.experiment.collect`), pretraining pipelines
(:mod:`~kneetune.experiment.prior`), interval statistics and plots live here too.
"""
