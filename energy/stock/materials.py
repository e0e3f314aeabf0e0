"""Specific cutting energies (J/mm³ = W·s/mm³): the energy the cut itself takes per volume removed.

Spindle power while cutting is modelled as the machine's air-cut spindle power plus ``k · MRR``
(``k`` from this table, MRR in mm³/s), the model behind the published machining-energy work
(Gutowski et al.'s specific energy, Kara & Li's SEC = C0 + C1/MRR, Balogun & Mativenga's "tip"
energy). The values are representative points inside the ranges of Kalpakjian & Schmid,
*Manufacturing Engineering and Technology*, table "Approximate range of energy requirements in
cutting operations" (at the drive motor, corrected for 80 % efficiency; sharp tools). Each entry
names its range: a shop that knows its own figure passes ``--material J_PER_MM3``.
"""

from __future__ import annotations

from energy.stock.errors import StockError

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Material:
    name: str
    specific_energy_j_mm3: float
    source: str


_KS = "Kalpakjian & Schmid, energy requirements in cutting,"
MATERIALS: dict[str, Material] = {m.name: m for m in (
    Material("aluminium-6061", 0.7, f"{_KS} aluminium alloys 0.4-1.1 J/mm3"),
    Material("aluminium-7075", 0.8, f"{_KS} aluminium alloys 0.4-1.1 J/mm3"),
    Material("magnesium", 0.45, f"{_KS} magnesium alloys 0.3-0.6 J/mm3"),
    Material("brass", 2.0, f"{_KS} copper alloys 1.4-3.3 J/mm3"),
    Material("cast-iron", 2.5, f"{_KS} cast irons 1.1-5.4 J/mm3"),
    Material("steel-1018", 2.9, f"{_KS} steels 2.7-9.3 J/mm3 (plain low-carbon, annealed: low end)"),
    Material("steel-1045", 3.5, f"{_KS} steels 2.7-9.3 J/mm3 (medium-carbon, normalised)"),
    Material("stainless-304", 4.1, f"{_KS} stainless steels 3.0-5.2 J/mm3"),
    Material("titanium-6al4v", 3.5, f"{_KS} titanium alloys 2-5 J/mm3"),
)}


def material(spec: str) -> Material:
    """A material by name, or a user's own value in J/mm³ (``"2.4"``). Raises ``ValueError`` with
    the accepted names."""
    key = spec.strip().lower()
    if key in MATERIALS:
        return MATERIALS[key]
    try:
        k = float(key)
    except ValueError:
        raise StockError(f"unknown material {spec!r}: use one of {', '.join(MATERIALS)} or a "
                         f"specific cutting energy in J/mm3 (e.g. 2.4)") from None
    if not 0.0 < k < 100.0:
        raise StockError(f"specific cutting energy {k} J/mm3 is out of range (0 < k < 100)")
    return Material(f"{k:g} J/mm3", k, "given by the user")
