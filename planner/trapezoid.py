"""The rest-to-rest trapezoid's phase times (thesis 5.2), a leaf that every planner module can
use: the conventional planner's moves and S-curves, the PMSM NLP's time scale and the
DC-equivalent reach bound."""

from __future__ import annotations

import math


def trapezoid_phases(distance: float, speed: float, accel: float) -> "tuple[float, float]":
    """(end of the acceleration ``t1``, rest-to-rest time ``T``) of a trapezoid over
    ``distance`` > 0 (thesis 5.2): ``V/A`` and ``X/V + V/A`` if it reaches ``V``, else ``√(X/A)``
    and twice that. Any consistent units."""
    if distance >= speed * speed / accel:
        t1 = speed / accel
        return t1, distance / speed + t1
    t1 = math.sqrt(distance / accel)
    return t1, 2.0 * t1


def trapezoid_time_s(distance: float, speed: float, accel: float) -> float:
    """Rest-to-rest time of a trapezoid (:func:`trapezoid_phases`; 0 for ``distance`` <= 0)."""
    if distance <= 0.0:
        return 0.0
    return trapezoid_phases(distance, speed, accel)[1]
