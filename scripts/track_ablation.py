"""``kneetune track`` on the footed adult with one of the fifth session's two walker changes undone.

    python scripts/track_ablation.py mass-only track --subject adult ...   # the old STF interval
    python scripts/track_ablation.py box-only track --subject adult ...    # the old body mass

``mass-only`` puts back the old STF interval of ``FOOT_RANGE`` (K x0.7-x4, B x0.2-x1.1, theta_e
-2..+24 deg); ``box-only`` puts back the old body mass (Winter's HAT fraction on the pelvis, the
Open-Source Leg's masses added on top: 70.07 kg at 70 kg).  Everything after the variant is the
``kneetune`` command line, run in this process (``--workers 1``).  docs/tracking.md, "Re-measured
on the fifth session's walker".
"""

from __future__ import annotations

import sys

import kneetune.subjects.presets_foot as presets_foot
from kneetune.subjects.model import Subject

OLD_STF = (0.7, 4.0, 0.2, 1.1, -2.0, 24.0)


def _not_reweighed(subject: Subject, mass_kg: float) -> Subject:
    del mass_kg
    return subject


def main() -> None:
    variant = sys.argv.pop(1)
    if variant == "mass-only":
        presets_foot.FOOT_RANGE = (OLD_STF, *presets_foot.FOOT_RANGE[1:])
    elif variant == "box-only":
        presets_foot.with_body_mass = _not_reweighed  # type: ignore[assignment]
    else:
        raise SystemExit(f"variant {variant!r} is not mass-only or box-only")
    from kneetune.cli.main import main as kneetune

    kneetune()


if __name__ == "__main__":
    main()
