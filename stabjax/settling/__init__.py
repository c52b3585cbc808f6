"""Settling: the tolerance, the ladder of levels, the settling time and its error, the status.

A trajectory's settling norm is watched against a geometric ladder of levels tol·10^j
(``levels_for``); the scan records, per level, the step of its last exit (``LadderCarry`` in
the batched scan, ``SettlingCarry`` step by step), from which the exit times t(ε) follow
(``exit_times``). ``settling_estimate`` extrapolates them to ε → 0 (Aitken Δ², or a law's known
tail exponent) within the phase interval of the final descent, with an error estimate;
``classify`` gives the trajectory's :class:`Status`. ``default_tolerance`` is the one rule for
tol that ``simulate`` and the sweep runner share.

The private modules, one job each: ``_status`` (the outcome codes), ``_tolerance`` (tolerance
defaults and the a priori residual), ``_ladder`` (levels, carries, exit times),
``_extrapolation`` (exit times to ε → 0), ``_estimate`` (which levels and phase interval the
settling time uses, its error bar, the status), ``_verdict`` (the step's-floor rule: whether a
trajectory inside tol has arrived at the origin or is IN_TOL).
"""

from ._estimate import (
    FLOOR_MARGIN,
    GAP_STEPS,
    KNOWN_FLOOR_MARGIN,
    KNOWN_GAP_STEPS,
    PERIODIC_STEP_ERROR,
    STEP_ERROR,
    SettlingContext,
    classify,
    dwell_levels,
    settling_estimate,
)
from ._extrapolation import ERROR_SAFETY, extrapolated_settling_time, known_exponent_settling_time
from ._ladder import (
    BELOW_TOL,
    LEVEL_RATIO,
    LEVELS,
    LEVELS_ABOVE,
    TOL_INDEX,
    LadderCarry,
    SettlingCarry,
    close_interval,
    exit_times,
    init_carry,
    init_ladder,
    levels_for,
    settling_carry,
    update_carry,
    update_ladder,
)
from ._status import STATUS_MEANINGS, STATUS_NAMES, Status
from ._tolerance import DEFAULT_TOLS, DTYPES, RESIDUAL_FACTOR, default_tolerance, residual_estimate
from ._verdict import (
    CLEAR_MARGIN,
    DESCENT_SHARE,
    ORDER_SHARE,
    RATIO_CEILING,
    descended_in_window,
    floor_verdict,
    predicted_floor_ratio,
    ratio,
    ratio_threshold,
    undecided,
)

__all__ = [
    "BELOW_TOL",
    "CLEAR_MARGIN",
    "DESCENT_SHARE",
    "ORDER_SHARE",
    "RATIO_CEILING",
    "DEFAULT_TOLS",
    "DTYPES",
    "ERROR_SAFETY",
    "FLOOR_MARGIN",
    "GAP_STEPS",
    "KNOWN_FLOOR_MARGIN",
    "KNOWN_GAP_STEPS",
    "LEVELS",
    "LEVELS_ABOVE",
    "LEVEL_RATIO",
    "PERIODIC_STEP_ERROR",
    "RESIDUAL_FACTOR",
    "STATUS_MEANINGS",
    "STATUS_NAMES",
    "STEP_ERROR",
    "TOL_INDEX",
    "LadderCarry",
    "SettlingCarry",
    "SettlingContext",
    "Status",
    "classify",
    "close_interval",
    "default_tolerance",
    "exit_times",
    "descended_in_window",
    "dwell_levels",
    "floor_verdict",
    "extrapolated_settling_time",
    "init_carry",
    "init_ladder",
    "known_exponent_settling_time",
    "levels_for",
    "predicted_floor_ratio",
    "ratio",
    "ratio_threshold",
    "residual_estimate",
    "settling_carry",
    "settling_estimate",
    "undecided",
    "update_carry",
    "update_ladder",
]
