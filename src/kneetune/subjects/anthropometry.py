"""Winter's segment fractions and the adult presets' ranges (shared by the point-footed and footed adults).

Segment masses as fractions of body mass and lengths as fractions of height,
from Winter, *Biomechanics and Motor Control of Human Movement* (Table 4.1).
"""

from __future__ import annotations

WINTER_THIGH = (0.100, 0.245)
WINTER_SHANK = (0.0465, 0.246)
WINTER_HAT = 0.678  #: head-arms-trunk, carried by the pelvis

ADULT_MASS_RANGE_KG = (50.0, 110.0)
ADULT_HEIGHT_RANGE_M = (1.55, 1.95)
