"""Numbers as the JSON files of a run show them: floats to SIGNIFICANT digits.

A metric computed by sums and means carries the rounding of its last bit (15.780000000000001);
written with all 17 digits it reads as a measurement it is not. `rounded` keeps SIGNIFICANT
significant digits of every float of a mapping (12: far below any quantity's physical resolution,
far above the noise), and leaves ints, bools, strings and None as they are. Only the metrics are
rounded; the arrays of results.npz keep every bit.
"""

from __future__ import annotations

import math

SIGNIFICANT = 12


def rounded(value):
    """`value` (a metric, or a mapping / list of them) with every finite float to SIGNIFICANT digits."""
    if isinstance(value, float):
        return float(f"{value:.{SIGNIFICANT}g}") if math.isfinite(value) else value
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [rounded(v) for v in value]
    return value
