"""The session report: one self-contained, printable HTML page (figures inlined as PNG data, no external file).

It holds the knee profiles before and after over the target, the convergence figure
(``kneetune tune --plot``'s, drawn from the run directory), the final parameters and the
event log.  Written to the session's directory as ``report.html``.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kneetune.phases import PHASE_NAMES
from kneetune.report.atomic import write_text_atomic
from kneetune.serve.plant import convergence_png

if TYPE_CHECKING:
    from kneetune.serve.session import Session

_LOCK = threading.Lock()  # pyplot's state is global: one figure at a time
_CSS = """
body{font-family:sans-serif;margin:2em;color:#111;max-width:60em}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #999}
table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #bbb;padding:.2em .5em;text-align:right}
th{background:#eee}td.l,th.l{text-align:left}img{max-width:100%}
@media print{body{margin:0}h2{page-break-after:avoid}img{page-break-inside:avoid}}
"""


def _png(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _profiles_png(session: Session, path: Path) -> Path | None:
    from kneetune.report.figures import plot_knee_profiles

    t = session.trial
    if t is None:
        return None
    rec = t.env.record
    curves: dict[str, Any] = {}
    styles: dict[str, str] = {}
    target = t.problem.target.profile_rad
    if target is not None:
        curves["target"] = np.asarray(target, dtype=float)
        styles["target"] = "k--"
    if rec.initial_profile_rad is not None:
        curves["before (initial impedance)"] = np.asarray(rec.initial_profile_rad, dtype=float)
    if rec.final_profile_rad is not None:
        curves["after (last validated impedance)"] = np.asarray(rec.final_profile_rad, dtype=float)
    if not curves:
        return None
    return plot_knee_profiles(path, curves, title=f"knee profile, session {session.id}", styles=styles)


def _impedance_table(session: Session) -> str:
    t = session.trial
    if t is None:
        return "<p>no trial</p>"
    rows = []
    initial = t.initial.to_array()
    final = session.validated.to_array() if session.validated is not None else None
    for m, name in enumerate(PHASE_NAMES):
        cells = [f'<td class="l">{name}</td>']
        for j in range(3):
            conv = math.degrees if j == 2 else float
            cells.append(f"<td>{conv(initial[m, j]):.4g}</td>")
            cells.append(f"<td>{conv(final[m, j]):.4g}</td>" if final is not None else "<td>-</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    head = ('<tr><th class="l">phase</th><th>K initial [N m/rad]</th><th>K final</th><th>B initial [N m s/rad]</th>'
            "<th>B final</th><th>theta_e initial [deg]</th><th>theta_e final</th></tr>")
    return "<table>" + head + "".join(rows) + "</table>"


def _target_table(session: Session) -> str:
    t = session.trial
    if t is None:
        return ""
    tgt = t.problem.target
    rows = "".join(f'<tr><td class="l">{n}</td><td>{math.degrees(p):.2f}</td><td>{d:.3f}</td></tr>'
                   for n, p, d in zip(PHASE_NAMES, tgt.peaks_rad, tgt.durations_s, strict=True))
    return (f"<p>source: {html.escape(tgt.source)}</p><table><tr><th class='l'>phase</th><th>peak [deg]</th>"
            f"<th>duration [s]</th></tr>{rows}</table>")


def _events_table(session: Session) -> str:
    rows = []
    for ev in session.events:
        detail = ev.get("detail")
        text = "" if detail is None else html.escape(str(detail))[:300]
        rows.append(f'<tr><td class="l">{html.escape(str(ev["t"]))}</td><td class="l">{html.escape(ev["client"])}'
                    f'</td><td class="l">{html.escape(ev["action"])}</td><td>{ev.get("cycle", "")}</td>'
                    f'<td class="l">{text}</td></tr>')
    return ("<table><tr><th class='l'>time (UTC)</th><th class='l'>client</th><th class='l'>action</th>"
            "<th>cycle</th><th class='l'>detail</th></tr>" + "".join(rows) + "</table>")


def render_report(session: Session) -> str:
    """The report's HTML text."""
    req = session.request
    cfg = req.config
    s = session.summary or {}
    with _LOCK, tempfile.TemporaryDirectory(prefix="kneetune-report-") as tmp:
        prof = _profiles_png(session, Path(tmp) / "profiles.png")
        conv = None
        if (session.run_dir / "trials" / "trial_0000.parquet").exists():
            conv = convergence_png(session.run_dir, Path(tmp) / "convergence.png")
        prof_img = f'<img alt="knee profiles" src="{_png(prof)}">' if prof else "<p>no measured cycle</p>"
        conv_img = f'<img alt="convergence" src="{_png(conv)}">' if conv else "<p>no record</p>"
    esc = html.escape
    facts = [
        ("session", session.id), ("state", session.state), ("plant", req.plant), ("subject", cfg.subject),
        ("tuner", cfg.tuner), ("target", str(req.target.to_dict())), ("pace", f"{req.pace} x{req.speed:g}"),
        ("gait cycles", str(session.cycles)), ("updates", str(session.updates)), ("resets", str(session.resets)),
        ("falls", str(session.falls)), ("success", str(s.get("success", "-"))),
        ("tuning cycles", str(s.get("tuning_cycles", "-"))), ("settings accepted", str(session.accepted or "no")),
        ("run directory", session.run_dir.name),
    ]
    if session.leg_timing:
        lt = session.leg_timing
        facts.append(("leg loop", f"{lt.get('rate_hz')} Hz, p99 {lt.get('period_p99_ms')} ms, "
                                  f"late ticks {lt.get('late_ticks')}, trips {len(lt.get('watchdog_trips') or [])}"))
    info = "".join(f'<tr><th class="l">{esc(k)}</th><td class="l">{esc(v)}</td></tr>' for k, v in facts)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>kneetune session {esc(session.id)}</title>
<style>{_CSS}</style></head><body>
<h1>kneetune tuning session {esc(session.id)}</h1>
<table>{info}</table>
<h2>Target</h2>{_target_table(session)}
<h2>Knee profile before and after</h2>{prof_img}
<h2>Convergence</h2>{conv_img}
<h2>Final parameters (last validated impedance)</h2>{_impedance_table(session)}
<h2>Events</h2>{_events_table(session)}
</body></html>
"""


def write_report(session: Session) -> Path:
    return write_text_atomic(session.run_dir / "report.html", render_report(session))
