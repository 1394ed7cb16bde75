"""Reading user files: one clear error for a missing, unreadable or malformed
file, and the per-phase table layout shared by impedance and target files;
and :func:`json_safe`, what every JSON file and ``--json`` line is written through."""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.phases import PHASE_NAMES


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as None and NumPy scalars as Python numbers (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.floating):
        return json_safe(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def _read(path: str | Path, what: str, kind: str, parse: Callable[[str], Any],
          error: type[Exception]) -> Any:
    p = Path(path)
    try:
        return parse(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} {str(p)!r} cannot be read: {exc}") from None
    except error as exc:
        raise ValueError(f"{what} {str(p)!r} is not valid {kind}: {exc}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML document at ``path``; ValueError naming ``what`` (e.g. "impedance file") otherwise."""
    data: dict[str, Any] = _read(path, what, "TOML", tomllib.loads, tomllib.TOMLDecodeError)
    return data


def read_json(path: str | Path, what: str) -> Any:
    """The JSON document at ``path``; ValueError naming ``what`` otherwise."""
    return _read(path, what, "JSON", json.loads, json.JSONDecodeError)


def phase_tables(data: Mapping[str, Any], source: str, keys: set[str]) -> list[dict[str, float]]:
    """One table per phase (``[STF]`` .. ``[SWE]``), each with keys from ``keys`` and
    numeric values; unknown or missing tables and keys, or non-numbers, raise ValueError."""
    unknown = set(data) - set(PHASE_NAMES)
    if unknown:
        raise ValueError(f"{source}: unknown table(s) {sorted(unknown)}; expected {', '.join(PHASE_NAMES)}")
    out = []
    for name in PHASE_NAMES:
        if name not in data:
            raise ValueError(f"{source}: missing table [{name}]")
        table = data[name]
        if not isinstance(table, Mapping):
            raise ValueError(f"{source}: [{name}] must be a table")
        bad = set(table) - keys
        if bad:
            raise ValueError(f"{source}: [{name}] has unknown key(s) {sorted(bad)}; allowed {sorted(keys)}")
        values = {}
        for key, v in table.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{source}: {name}.{key} = {v!r} is not a number")
            values[key] = float(v)
        out.append(values)
    return out


def required(table: Mapping[str, float], key: str, source: str, phase: str) -> float:
    if key not in table:
        raise ValueError(f"{source}: [{phase}] is missing {key}")
    return table[key]


def angle_rad(table: Mapping[str, float], stem: str, source: str, phase: str) -> float:
    """``{stem}_deg`` or ``{stem}_rad`` (exactly one of them), in radians."""
    deg, rad = f"{stem}_deg", f"{stem}_rad"
    if (deg in table) == (rad in table):
        raise ValueError(f"{source}: [{phase}] needs exactly one of {deg}, {rad}")
    return math.radians(table[deg]) if deg in table else table[rad]
