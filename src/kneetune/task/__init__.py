"""The tuning task, as tuners see it: the per-phase learning problem, targets, noise and the trial protocol.

Data flow: subject + simulator -> :mod:`~kneetune.task.targets` (what to
reach) -> :mod:`~kneetune.task.initial` (where a trial starts) ->
:mod:`~kneetune.task.env` (one impedance update: walk, measure, reset) under
:mod:`~kneetune.task.protocol`'s settings.  Tuners (:mod:`kneetune.tuners`)
see only this layer and never the simulator; the experiments that run them
live in :mod:`kneetune.experiment`.
"""
