"""Warnings attributed to the user's call: the first frame outside the stabjax package.

``warnings.warn(..., stacklevel=N)`` with a fixed N names a stabjax line whenever the call
reaches the warning through another stabjax function (a sweep calling ``simulate``).
"""

from __future__ import annotations

import os
import sys
import warnings

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def caller_stacklevel() -> int:
    """The ``stacklevel`` of the innermost frame outside stabjax, counted from the caller of ``warn``."""
    frame = sys._getframe(2)  # the function that called warn
    level = 2
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame = frame.f_back
        level += 1
    return level


def warn(message: str, category: type[Warning] = UserWarning) -> None:
    """``warnings.warn(message, category)`` pointing at the user's line, not at stabjax's."""
    warnings.warn(message, category, stacklevel=caller_stacklevel())
