"""Unit systems of the exported files: one table, used alike by the Rhino model and the CSV/JSON schedules.

Geometry is computed in metres.  An export with ``units="millimeters"`` scales
every value by (units per metre) to the power of its length dimension (the
units of :data:`graph_engine.node.UNITS`: ``m`` 1, ``m^2`` 2, ``1/m`` -1,
angles 0) and names it with the unit's label (``mm``, ``mm2``, ``per_mm``,
``deg``).
"""
from __future__ import annotations

from graph_engine.node import UNITS

__all__ = ["UNIT_SYSTEMS", "unit_factor", "unit_label", "labelled"]

#: Unit system name -> (rhino3dm.UnitSystem member, abbreviation, units per metre).
UNIT_SYSTEMS = {
    "meters": ("Meters", "m", 1.0),
    "millimeters": ("Millimeters", "mm", 1000.0),
    "centimeters": ("Centimeters", "cm", 100.0),
    "feet": ("Feet", "ft", 1.0 / 0.3048),
    "inches": ("Inches", "in", 1.0 / 0.0254),
}


def _power(unit: str) -> int:
    try:
        return UNITS[unit or ""]
    except KeyError:
        raise ValueError(f"unknown unit {unit!r}; units: {[u for u in UNITS if u]}") from None


def unit_factor(unit: str, system: str) -> float:
    """What a value in ``unit`` (a metre-based unit of ``UNITS``) is multiplied by in the unit ``system``.

    >>> unit_factor("m^2", "millimeters"), unit_factor("deg", "millimeters"), unit_factor("1/m", "millimeters")
    (1000000.0, 1.0, 0.001)
    """
    return UNIT_SYSTEMS[system][2] ** _power(unit)


def unit_label(unit: str, system: str) -> str:
    """The unit's name in ``system`` as it goes into a column name: ``mm``, ``mm2``, ``per_mm``, ``deg`` or ``""``.

    >>> [unit_label(u, "millimeters") for u in ("m", "m^2", "m^3", "1/m", "1/m^2", "deg", "rad", "")]
    ['mm', 'mm2', 'mm3', 'per_mm', 'per_mm2', 'deg', 'rad', '']
    """
    power = _power(unit)
    if power == 0:
        return unit if unit in ("deg", "rad") else ""
    abbr = UNIT_SYSTEMS[system][1]
    base = abbr + (str(abs(power)) if abs(power) > 1 else "")
    return base if power > 0 else "per_" + base


def labelled(name: str, unit: str, system: str) -> str:
    """The column ``name`` with its unit label appended, unless it already ends with it.

    >>> labelled("area", "m^2", "meters"), labelled("ruling_angle_deg", "deg", "feet"), labelled("twist", "", "feet")
    ('area_m2', 'ruling_angle_deg', 'twist')
    """
    label = unit_label(unit, system)
    return name if not label or name.endswith("_" + label) else f"{name}_{label}"
