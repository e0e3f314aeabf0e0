"""The rest-to-rest trapezoid's time (thesis 5.2), a leaf that every planner module can use:
the conventional planner's moves, the PMSM NLP's time scale and the DC-equivalent reach bound."""

from __future__ import annotations

import math


def trapezoid_time_s(distance: float, speed: float, accel: float) -> float:
    """Rest-to-rest time of a trapezoid (thesis 5.2): ``X/V + V/A`` if it reaches ``V``, else
    ``2√(X/A)``. Any consistent units (``distance`` >= 0)."""
    if distance <= 0.0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)
