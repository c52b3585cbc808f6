"""``quiet(function, ...)``: call it with its warnings (hypotheses, floors) silenced, for sweeps whose
warnings a test does not look at."""

import warnings


def quiet(function, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return function(*args, **kwargs)
