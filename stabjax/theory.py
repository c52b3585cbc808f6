"""The paper's sufficient gain bounds and a report of a theorem's hypotheses.

``g`` (``eq:condition_gain``) and ``h`` (``def.h``) are the explicit lower bounds on the
last gain in Theorems ``thmDI`` and ``thm:DI_modif_nu``; ``g2_bound`` is the bound of
Theorem ``thmG2``. A law's ``theory()`` returns a :class:`TheoryReport`: every
hypothesis of its theorem with the numbers on both sides and whether it holds.
Parameters outside the hypotheses are allowed (users explore beyond the theory); only
formulas that are undefined or discontinuous raise ``ValueError`` at construction.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def g(l, kappa, k1):
    """Gain bound of Theorem ``thmDI`` (``eq:condition_gain``).

    g(l, κ, k1) = 2l(1+κ)² / ((l+1)(1+κ)+κ) · 2^{(l-1)((l+1)(1+κ)+κ) / (l(1+κ))} · k1^{1/(1+κ)}.
    """
    return h(l, kappa, 0.0, k1)


def h(l, kappa, nu, k1):
    """Gain bound of Theorem ``thm:DI_modif_nu`` (``def.h``); ``h(l, κ, 0, k1) = g(l, κ, k1)``.

    With s = 1+κ-ν:  h = 2l s² / ((l+1)s+κ) · 2^{(l-1)((l+1)s+κ) / (l s)} · k1^{1/s}.
    """
    l, kappa, nu, k1 = (np.asarray(v, dtype=float) for v in (l, kappa, nu, k1))
    s = 1.0 + kappa - nu
    alpha_plus_kappa = (l + 1.0) * s + kappa
    return 2.0 * l * s**2 / alpha_plus_kappa * 2.0 ** ((l - 1.0) * alpha_plus_kappa / (l * s)) * k1 ** (1.0 / s)


def g2_bound(kappa, k1):
    """Gain bound of Theorem ``thmG2``: (1-κ²)/(2+κ) · 2^{(1-4κ-3κ²)/(1-κ²)} · k1^{1/(1+κ)}."""
    kappa, k1 = np.asarray(kappa, dtype=float), np.asarray(k1, dtype=float)
    return (
        (1.0 - kappa**2)
        / (2.0 + kappa)
        * 2.0 ** ((1.0 - 4.0 * kappa - 3.0 * kappa**2) / (1.0 - kappa**2))
        * k1 ** (1.0 / (1.0 + kappa))
    )


def slider_k4_bound(kappa2, k3):
    """Bound of ``condition-k4``: g(1/(1+κ2), κ2, k3) = 2^{-2κ2} k3^{1/(1+κ2)}."""
    kappa2, k3 = np.asarray(kappa2, dtype=float), np.asarray(k3, dtype=float)
    return 2.0 ** (-2.0 * kappa2) * k3 ** (1.0 / (1.0 + kappa2))


_RELATIONS = {
    ">": np.greater,
    ">=": np.greater_equal,
    "<": np.less,
    "<=": np.less_equal,
}


@dataclasses.dataclass(frozen=True)
class Condition:
    """One hypothesis ``lhs relation rhs`` of a theorem, evaluated on concrete numbers.

    ``holds`` is ``True``/``False`` (an array for batched parameters), or ``None`` when the
    paper gives no explicit bound (for example the slider's "large enough" k5, k6).
    """

    name: str
    label: str
    lhs_name: str
    lhs: object
    relation: str
    rhs_name: str
    rhs: object
    holds: object
    note: str = ""

    @property
    def key(self) -> str:
        """A short identifier usable as a variable name (for example in sweep results)."""
        return self.name

    def describe(self) -> str:
        if self.holds is None:
            verdict = "not checkable"
        elif np.ndim(self.holds) == 0:
            verdict = "holds" if bool(self.holds) else "FAILS"
        else:
            held = np.asarray(self.holds)
            verdict = f"holds at {int(held.sum())}/{held.size} points"
        lhs = _fmt(self.lhs)
        rhs = _fmt(self.rhs)
        right = rhs if self.rhs_name == rhs else f"{self.rhs_name} = {rhs}"
        text = f"{self.lhs_name} = {lhs} {self.relation} {right} [{self.label}]: {verdict}"
        return text + (f" ({self.note})" if self.note else "")


def _fmt(value) -> str:
    if value is None:
        return "?"
    array = np.asarray(value)
    if array.ndim == 0:
        return f"{float(array):.6g}"
    return np.array2string(array, precision=6, threshold=8)


def condition(name, label, lhs_name, lhs, relation, rhs_name, rhs, note="") -> Condition:
    """Evaluate ``lhs relation rhs`` elementwise and package it as a :class:`Condition`."""
    lhs_value = np.asarray(lhs, dtype=float)
    rhs_value = np.asarray(rhs, dtype=float)
    holds = _RELATIONS[relation](lhs_value, rhs_value)
    holds = bool(holds) if np.ndim(holds) == 0 else holds
    return Condition(name, label, lhs_name, lhs_value, relation, rhs_name, rhs_value, holds, note)


def unknown_condition(name, label, lhs_name, lhs, note) -> Condition:
    """A hypothesis the paper states only as "large enough", with no explicit bound."""
    return Condition(name, label, lhs_name, np.asarray(lhs, dtype=float), ">=", "K", None, None, note)


def in_interval(name, label, symbol, value, low, high, low_closed=False, high_closed=False):
    """Two conditions low < value < high (with closed ends where asked)."""
    return (
        condition(f"{name}_lower", label, symbol, value, ">=" if low_closed else ">", "lower", low),
        condition(f"{name}_upper", label, symbol, value, "<=" if high_closed else "<", "upper", high),
    )


@dataclasses.dataclass(frozen=True)
class TheoryReport:
    """The hypotheses of one theorem evaluated at a law's parameters."""

    theorem: str
    law: str
    conditions: tuple[Condition, ...]

    @property
    def holds(self):
        """True when every checkable condition holds (elementwise for batched parameters)."""
        checkable = [c.holds for c in self.conditions if c.holds is not None]
        if not checkable:
            return True
        # conditions on unbatched parameters are scalars: broadcast before reducing
        result = np.logical_and.reduce(np.broadcast_arrays(*[np.asarray(c) for c in checkable]))
        return bool(result) if np.ndim(result) == 0 else result

    @property
    def unchecked(self) -> tuple[Condition, ...]:
        return tuple(c for c in self.conditions if c.holds is None)

    def __getitem__(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(f"{self.theorem} has no condition {name!r}; it has {[c.name for c in self.conditions]}")

    def as_dict(self) -> dict:
        return {c.name: c.holds for c in self.conditions}

    def __str__(self) -> str:
        lines = [f"{self.law}: hypotheses of Theorem {self.theorem}"]
        lines += ["  " + c.describe() for c in self.conditions]
        overall = self.holds
        if np.ndim(overall) == 0:
            lines.append("  => all checkable hypotheses " + ("hold" if overall else "do NOT hold"))
        if self.unchecked:
            lines.append("  (" + ", ".join(c.name for c in self.unchecked) + ": no explicit bound in the paper)")
        return "\n".join(lines)


def is_finite_number(value) -> bool:
    return bool(np.all(np.isfinite(np.asarray(value, dtype=float))))


__all__ = [
    "Condition",
    "TheoryReport",
    "condition",
    "g",
    "g2_bound",
    "h",
    "in_interval",
    "slider_k4_bound",
    "unknown_condition",
]
