"""The outcome of one trajectory, as an integer code (no exceptions inside jit)."""

from __future__ import annotations

import enum


class Status(enum.IntEnum):
    """Outcome of one trajectory (int8 in results; ``flag_values``/``flag_meanings`` in files)."""

    SETTLED = 0  #: arrived at the origin: inside tol until t1, on a floor the step explains
    NOT_SETTLED = 1  #: outside the tolerance ball at t1 and not on a numerical floor
    CHATTERING = 2  #: stuck above tolerance on a small floor that no longer decreases
    DIVERGED = 3  #: non-finite state or beyond the blow-up bound
    IN_TOL = 4  #: inside tol at t1 but not at the origin: a residual the law holds, or a tail still descending
    BOUNDARY = 5  #: arrived, but the settling period still flips at the finest step: T(x0) jumps here


#: lower-case names in code order, e.g. for tables and plots
STATUS_NAMES = tuple(status.name.lower() for status in Status)
#: the CF ``flag_meanings`` attribute of a status variable
STATUS_MEANINGS = " ".join(STATUS_NAMES)
