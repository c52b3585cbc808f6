"""Type and range checks of spec values that raise :class:`SpecError` naming the file and key."""

from __future__ import annotations

import math

import numpy as np


class SpecError(ValueError):
    """A spec file is invalid: ``file: key: what was expected``."""

    def __init__(self, source, key, message):
        self.source, self.key, self.message = str(source), key, message
        super().__init__(f"{source}: {key}: {message}")


def type_name(value) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }.get(type(value), type(value).__name__)


class Checker:
    def __init__(self, source):
        self.source = source

    def fail(self, key, expected):
        raise SpecError(self.source, key or "(top level)", f"expected {expected}")

    def keys(self, where, table, required=(), optional=()):
        prefix = f"{where}." if where else ""
        for key in table:
            if key not in required and key not in optional:
                allowed = sorted((*required, *optional))
                raise SpecError(self.source, f"{prefix}{key}", f"unknown key; allowed keys here are {allowed}")
        for key in required:
            if key not in table:
                raise SpecError(self.source, f"{prefix}{key}", "missing key (required)")

    def table(self, key, value):
        if not isinstance(value, dict):
            self.fail(key, f"a table, got {type_name(value)}")
        return value

    def list(self, key, value, length=None):
        if not isinstance(value, list):
            self.fail(key, f"a list, got {type_name(value)}")
        if length is not None and len(value) != length:
            self.fail(key, f"a list of {length} items, got {len(value)}")
        return value

    def string(self, key, value):
        if not isinstance(value, str):
            self.fail(key, f"a string, got {type_name(value)}")
        return value

    def choice(self, key, value, choices, what=None):
        if not isinstance(value, str) or value not in choices:
            got = repr(value) if isinstance(value, str) else type_name(value)
            self.fail(key, f"{what + ': ' if what else ''}one of {list(choices)}, got {got}")
        return value

    def number(self, key, value, low=None, high=None, closed=True):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"a number, got {type_name(value)}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(key, f"a finite number, got {value}")
        if low is not None and (value < low or (not closed and value == low)):
            self.fail(key, f"a number {'>=' if closed else '>'} {low:g}, got {value:g}")
        if high is not None and (value > high or (not closed and value == high)):
            self.fail(key, f"a number {'<=' if closed else '<'} {high:g}, got {value:g}")
        return value

    def integer(self, key, value, low=None, what=None):
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"{what or 'an integer'}, got {type_name(value)}")
        if low is not None and value < low:
            self.fail(key, f"{what or f'an integer >= {low}'}, got {value}")
        return value


def parse_values(check, key, value) -> np.ndarray:
    """Swept values: an explicit list, or ``{start, stop, num, scale = "linear"|"log"}``."""
    if isinstance(value, list):
        if not value:
            check.fail(key, "a non-empty list of numbers")
        values = np.array([check.number(f"{key}[{i}]", v) for i, v in enumerate(value)])
    elif isinstance(value, dict):
        check.keys(key, value, required=("start", "stop", "num"), optional=("scale",))
        start = check.number(f"{key}.start", value["start"])
        stop = check.number(f"{key}.stop", value["stop"])
        num = check.integer(f"{key}.num", value["num"], low=1)
        scale = value.get("scale", "linear")
        check.choice(f"{key}.scale", scale, ("linear", "log"))
        if scale == "log":
            if start <= 0 or stop <= 0:
                check.fail(key, f"positive start and stop for a log range, got start = {start}, stop = {stop}")
            values = np.geomspace(start, stop, num)
        else:
            values = np.linspace(start, stop, num)
        if num > 1 and start == stop:
            check.fail(key, f"start != stop for a range of {num} values")
    else:
        check.fail(key, f"a list of numbers or a table {{start, stop, num, scale}}, got {type_name(value)}")
    if len(np.unique(values)) != len(values):
        check.fail(key, f"distinct values, got {values.tolist()}")
    return values
