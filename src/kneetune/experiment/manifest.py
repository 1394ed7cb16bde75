"""A trial's manifest: every file of a finished trial, with its size and SHA-256, checked on resume.

A trial's summary (``trials/trial_NNNN.json``), written last and atomically,
carries the trial's manifest under ``"manifest"``: for the Parquet record
and each artefact (``trial_NNNN_<name>.json``) its size in bytes, its SHA-256
and, for the record, its row count.  One manifest per trial keeps the cost of
a trial constant however many trials a run has.

On resume (:func:`trial_problem`) each finished trial's files are checked
against its manifest: present, the same size and checksum, the record a
Parquet file with the record's columns and row count, each artefact valid
JSON.  A trial of a run written before manifests existed is checked the same
way without the checksums (the record is read whole) and gets its manifest.
A damaged trial is run again (:func:`rerun_damaged`), and the run says so in
one line per trial; so is a record left without its summary (a run stopped
between the two).
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from kneetune.phases import PHASE_NAMES
from kneetune.report.atomic import write_text_atomic
from kneetune.task.dataset import RECORD_COLUMNS
from kneetune.task.protocol import ProtocolConfig
from kneetune.task.success import final_inside, held_at_end

Notice = Callable[[str], None]


def end_state(inside: Any, protocol: ProtocolConfig) -> dict[str, Any]:
    """``final_inside`` (per phase: inside the tolerance on the last update) and ``held_at_end``
    (the ``held`` criterion's test on the last updates) of a trial's history of inside flags."""
    last = final_inside(inside)
    return {
        "final_inside": None if last is None else dict(zip(PHASE_NAMES, last, strict=True)),
        "held_at_end": held_at_end(inside, protocol.success_window, protocol.success_required),
    }


def _stem(index: int) -> str:
    return f"trial_{index:04d}"


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _artefacts(tdir: Path, stem: str) -> list[Path]:
    return sorted(p for p in tdir.glob(f"{stem}_*.json") if not p.name.startswith("."))


def trial_manifest(out_dir: str | Path, index: int) -> dict[str, Any]:
    """The manifest of trial ``index``'s record and artefacts as they are on disk now."""
    tdir = Path(out_dir) / "trials"
    stem = _stem(index)
    record = tdir / f"{stem}.parquet"
    files: dict[str, Any] = {record.name: {"bytes": record.stat().st_size, "sha256": sha256_of(record),
                                           "rows": pq.read_metadata(record).num_rows}}
    for p in _artefacts(tdir, stem):
        files[p.name] = {"bytes": p.stat().st_size, "sha256": sha256_of(p)}
    return files


def _record_problem(path: Path, rows: int | None) -> str | None:
    try:
        schema = pq.read_schema(path)
        n = pq.read_metadata(path).num_rows
        if rows is None:  # no checksum to rely on: decode it whole
            pq.read_table(path)
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        return f"is not a readable Parquet file ({' '.join(str(exc).split())[:120]})"
    missing = [c for c in RECORD_COLUMNS if c not in schema.names]
    if missing:
        return f"lacks the record column{'s' if len(missing) > 1 else ''} {', '.join(missing[:4])}"
    if rows is not None and n != rows:
        return f"has {n} rows, its manifest {rows}"
    if n == 0:
        return "has no rows"
    return None


def _file_problem(path: Path, entry: dict[str, Any] | None) -> str | None:
    if not path.is_file():
        return "is missing"
    if entry is not None:
        if path.stat().st_size != entry.get("bytes"):
            return f"has {path.stat().st_size} bytes, its manifest {entry.get('bytes')}"
        if sha256_of(path) != entry.get("sha256"):
            return "does not match its checksum in the manifest"
    if path.suffix == ".parquet":
        return _record_problem(path, None if entry is None else entry.get("rows"))
    try:
        json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"is not valid JSON ({' '.join(str(exc).split())[:80]})"
    return None


_VERIFIED: dict[tuple[str, int, int], str | None] = {}  # (summary path, size, mtime) -> problem


def trial_problem(out_dir: str | Path, index: int, summary: dict[str, Any]) -> str | None:
    """What is wrong with finished trial ``index``'s files, in words naming the file (None: nothing)."""
    tdir = Path(out_dir) / "trials"
    stem = _stem(index)
    own = tdir / f"{stem}.json"
    st = own.stat()
    key = (str(own.resolve()), st.st_size, st.st_mtime_ns)
    if key in _VERIFIED:
        return _VERIFIED[key]
    manifest = summary.get("manifest")
    if isinstance(manifest, dict):
        entries: dict[str, dict[str, Any] | None] = {
            str(k): (v if isinstance(v, dict) else {}) for k, v in manifest.items()}
        if f"{stem}.parquet" not in entries:
            entries[f"{stem}.parquet"] = {}
    else:  # a run written before manifests: structure only
        entries = {f"{stem}.parquet": None, **{p.name: None for p in _artefacts(tdir, stem)}}
    problem = None
    for name, entry in entries.items():
        why = _file_problem(tdir / name, entry)
        if why is not None:
            problem = f"{tdir / name} {why}"
            break
    _VERIFIED[key] = problem
    return problem


def _print_notice(line: str) -> None:
    print(f"kneetune: note: {line}", file=sys.stderr, flush=True)


def rerun_damaged(out_dir: str | Path, trials: int, done: dict[int, dict[str, Any]],
                  protocol: ProtocolConfig, notice: Notice | None = None) -> None:
    """Under the run's lock, before its first trial: say which trials will run again and why
    (one line each), removing a damaged trial's summary so that it counts as unfinished; give
    each finished trial of an older run its manifest and end state.  ``done`` (finished
    trials, :func:`check_run_dir`'s) loses the damaged ones."""
    say = notice or _print_notice
    tdir = Path(out_dir) / "trials"
    for i in range(trials):
        stem = _stem(i)
        record, own = tdir / f"{stem}.parquet", tdir / f"{stem}.json"
        if i not in done:
            if record.exists() and not own.exists():
                say(f"trial {i} in {str(out_dir)!r} has a record but no summary (stopped while its files were "
                    "written); running it again")
            continue
        problem = trial_problem(out_dir, i, done[i])
        if problem is not None:
            say(f"trial {i} in {str(out_dir)!r} is damaged: {problem}; running it again")
            own.unlink()
            del done[i]
        elif not isinstance(done[i].get("manifest"), dict) or "final_inside" not in done[i]:
            done[i] = _upgraded(out_dir, i, done[i], protocol)


def _upgraded(out_dir: str | Path, index: int, summary: dict[str, Any], protocol: ProtocolConfig) -> dict[str, Any]:
    """An older run's trial summary with its manifest and end state added (rewritten atomically)."""
    tdir = Path(out_dir) / "trials"
    stem = _stem(index)
    out = dict(summary)
    if "final_inside" not in out:
        table = pq.read_table(tdir / f"{stem}.parquet", columns=[f"inside_{p}" for p in PHASE_NAMES])
        cols = [table.column(f"inside_{p}").to_pylist() for p in PHASE_NAMES]
        out.update(end_state(list(zip(*cols, strict=True)), protocol))
    out["manifest"] = trial_manifest(out_dir, index)
    write_text_atomic(tdir / f"{stem}.json", json.dumps(out, indent=1, allow_nan=False))
    return out
