"""Trained policies saved with a trial and restored into a later one (the dHDP paper's testing stage).

A tuner whose learnt policy can be carried over writes it as the trial artefact
``policy`` (``trials/trial_NNNN_policy.json``: ``{"tuner": name, "phases": [4 entries]}``)
and reads it back through its config field ``policy_file`` (``kneetune tune --policy FILE``,
``kneetune track --policies DIR``).  What each entry holds is the tuner's business (dHDP:
actor and critic weights; FPI: the policy weights K and the last Q weights).
"""

from __future__ import annotations

from typing import Any

from kneetune.fileio import read_json

#: the artefact name under which a tuner saves its policy
POLICY_ARTEFACT = "policy"


def load_policy(path: str, tuner: str) -> list[dict[str, Any]]:
    """The four phases' entries of a ``_policy.json`` artefact written by ``tuner``
    (ValueError naming the file otherwise)."""
    data = read_json(path, "policy file")
    phases = data.get("phases") if isinstance(data, dict) else None
    if not isinstance(phases, list) or len(phases) != 4 or not all(isinstance(v, dict) for v in phases):
        raise ValueError(f"policy file {path!r} needs 4 phase entries under 'phases'")
    if data.get("tuner") != tuner:
        raise ValueError(f"policy file {path!r} was written by tuner {data.get('tuner')!r}, not {tuner!r}")
    return phases


def policy_document(tuner: str, phases: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``policy`` artefact of ``tuner`` from its four phases' entries."""
    return {"tuner": tuner, "phases": phases}
