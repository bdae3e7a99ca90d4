"""Unit factors: the stack computes in SI (m, rad, s) and documents and reports in mm and degrees.

Multiply a value in the SI unit by the factor to get it in the reported one (``pitch_rad * DEG`` is degrees,
``plunge_m * MM`` millimetres); ``RAD`` is the way back for angles.
"""

from __future__ import annotations

import math

DEG = 180.0 / math.pi
"""Degrees per radian."""
RAD = math.pi / 180.0
"""Radians per degree."""
MM = 1000.0
"""Millimetres per metre."""
