"""How a configurable value is declared: its kind, unit, range, default and help (``param``). Pure.

A pass's parameters (``passes/registry``) and the fields of the model's records a config holds (``model``: a wind,
a collider shape) are dataclass fields declared with ``param``; the config loader checks a value by its field's
declaration, and the listings, the panel and the report schema read the same declarations.
"""

from __future__ import annotations

import re
from dataclasses import field

# The kinds the config loader knows (config._value): ``number`` (a float), ``integer`` (a whole number),
# ``choice``, ``bool``, ``pair`` (a number or ``[root, tip]``, linear over the chain), ``vector`` (three numbers, a
# direction: any but the zero vector, normalised where it is used), ``point`` (three numbers, each within the
# range), ``colliders`` (names of the config's top-level collider groups), ``record`` (a mapping holding the fields of the ``record`` type, or null),
# ``frames`` (a list of whole frames and ``"first-last"`` ranges, ``frame_entry``, or one of the words in ``choices``).
KINDS = ("number", "integer", "choice", "bool", "pair", "vector", "point", "colliders", "record", "frames")


def param(default, *, kind: str = "number", unit: str = "", low: float | None = None, high: float | None = None,
          low_open: bool = False, choices: tuple = (), option: bool = False, record: type | None = None,
          steers_evaluation: bool = False, help: str = ""):
    """A declared value. ``low``/``high`` bound it (``low_open``: strictly above ``low``; a pair's two numbers and a
    point's three each); every number has both, so no value a config gives can overflow a pass. ``option``: beyond
    the paper (presets list it only when they set it); ``kind`` one of KINDS; ``record``: the dataclass a ``record``
    holds, its own fields declared with ``param``; ``steers_evaluation``: the value decides where Blender evaluates
    the rig (a world-space pass's steps), so a fit, which evaluates the rig once, holds it as given."""
    assert kind in KINDS, kind
    assert (kind == "record") == (record is not None), (kind, record)
    meta = {"kind": kind, "unit": unit, "low": low, "high": high, "low_open": low_open, "choices": choices,
            "option": option, "record": record, "steers_evaluation": steers_evaluation, "help": help}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def number_text(x: float) -> str:
    """A bound as text: whole numbers in full (``4294967295``), others short (``1e-06``)."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


def range_text(low: float | None, high: float | None, low_open: bool = False) -> str:
    """``0..1``, ``> 0, <= 1000``, ``> 0``, ``>= 0``, ``<= 1`` or nothing."""
    if low is not None and high is not None:
        return f"> {number_text(low)}, <= {number_text(high)}" if low_open else f"{number_text(low)}..{number_text(high)}"
    if low is not None:
        return f"{'>' if low_open else '>='} {number_text(low)}"
    return f"<= {number_text(high)}" if high is not None else ""


def range_problem(value: float, low: float | None, high: float | None, low_open: bool = False,
                  unit: str = "") -> str | None:
    """Why ``value`` is outside the range (one phrase with the value and the range), or None."""
    unit = " " + unit if unit else ""
    if low is not None and high is not None and not low_open:
        if not low <= value <= high:
            return f"must be between {number_text(low)} and {number_text(high)}{unit} (got {value})"
        return None
    whole = f"; range {range_text(low, high, low_open)}{unit}" if low is not None and high is not None else ""
    if low is not None and not (value > low if low_open else value >= low):
        return f"must be {'>' if low_open else '>='} {number_text(low)}{unit} (got {value}){whole}"
    if high is not None and not value <= high:
        return f"must be <= {number_text(high)}{unit} (got {value}){whole}"
    return None


_FRAME_RANGE = re.compile(r"\s*(-?\d+)\s*-\s*(-?\d+)\s*")


def frame_entry(value) -> tuple[int, int]:
    """One entry of a ``frames`` value as ``(first, last)``: a whole frame (``12``), or a string ``"first-last"``
    of two whole frames, first <= last (``"40-60"``, ``"-5--2"``). ValueError saying what is wrong."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value, value
    if isinstance(value, str):
        match = _FRAME_RANGE.fullmatch(value)
        if match is None:
            raise ValueError(f"{value!r} is not a frame range: give 'first-last' with whole frames, e.g. '40-60'")
        first, last = int(match[1]), int(match[2])
        if last < first:
            raise ValueError(f"range {value!r} ends before it starts")
        return first, last
    raise ValueError(f"expected a whole frame or a 'first-last' range, got {value!r}")


def frame_text(value) -> int | str:
    """A ``frames`` entry as a config writes it back: a frame as itself, a range as ``"first-last"``."""
    first, last = frame_entry(value)
    return first if isinstance(value, int) else f"{first}-{last}"
