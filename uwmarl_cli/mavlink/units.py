"""The units of MAVLink fields as the dialect declares them, and the units uwmarl stores them in."""

from __future__ import annotations

from uwmarl_cli.mavlink._dialect import ardupilotmega

#: A MAVLink field's unit -> (the unit stored, its column suffix, the factor to it). Fields in
#: another unit (or none) are stored as sent.
UNITS: dict[str, tuple[str, str, float]] = {
    "cdegC": ("°C", "c", 0.01),
    "degC": ("°C", "c", 1.0),
    "degE7": ("deg", "deg", 1e-7),
    "degE5": ("deg", "deg", 1e-5),
    "cdeg": ("deg", "deg", 0.01),
    "deg": ("deg", "deg", 1.0),
    "mm": ("m", "m", 1e-3),
    "cm": ("m", "m", 1e-2),
    "dm": ("m", "m", 0.1),
    "m": ("m", "m", 1.0),
    "mm/s": ("m/s", "m_s", 1e-3),
    "cm/s": ("m/s", "m_s", 1e-2),
    "m/s": ("m/s", "m_s", 1.0),
    "mV": ("V", "v", 1e-3),
    "cV": ("V", "v", 1e-2),
    "V": ("V", "v", 1.0),
    "mA": ("A", "a", 1e-3),
    "cA": ("A", "a", 1e-2),
    "A": ("A", "a", 1.0),
    "hPa": ("hPa", "hpa", 1.0),
    "mbar": ("hPa", "hpa", 1.0),
    "kPa": ("hPa", "hpa", 10.0),
    "Pa": ("hPa", "hpa", 0.01),
    "%": ("%", "pct", 1.0),
    "c%": ("%", "pct", 0.01),
    "d%": ("%", "pct", 0.1),
}


def unit_suffix(source: str) -> str:
    """The column suffix of the unit a MAVLink `MESSAGE.field` is stored in (`c` for cdegC), or ''."""
    message, _, fieldname = source.partition(".")
    try:
        unit = ardupilotmega().layout(message).units.get(fieldname)
    except KeyError:
        return ""
    return UNITS.get(unit or "", ("", "", 1.0))[1]
