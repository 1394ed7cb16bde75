"""README and the CLI describe the tutorial walker as the code builds it (5 segments of 1 kg: 5 kg)."""

from __future__ import annotations

import re
from pathlib import Path

from kneetune.cli.common import SUBJECT_HELP
from kneetune.subjects import make_subject

ROOT = Path(__file__).resolve().parents[1]


def test_the_tutorial_mass_in_readme_and_help_is_the_subject_mass() -> None:
    mass = make_subject("tutorial").body_mass_kg
    assert mass == 5.0  # pelvis, two thighs, two shanks of 1 kg (shared/reference/seed-walker-facts.md)
    for text in (ROOT.joinpath("README.md").read_text(), SUBJECT_HELP):
        assert "1-kg walker" not in text and "1-kg tutorial walker" not in text
        said = [float(m) for m in re.findall(r"tutorial walker \(5 segments of 1 kg each: (\d+) kg\)|"
                                              r"tutorial \(the papers' walker, 5 segments of 1 kg: (\d+) kg\)", text)
                for m in m if m]
        assert said == [mass]
