"""Floating-point configuration.

stabjax computes in float64 by default: finite-time laws are non-Lipschitz at the
origin, and settling tolerances of 1e-6 or below are meaningless in float32 (its floor
is documented in ``docs/numerics.md``). JAX only allows float64 once the global flag
``jax_enable_x64`` is set, so importing stabjax sets it, unless the environment
variable ``STABJAX_ENABLE_X64=0`` is present.

The flag changes only the *default* dtype of arrays built from Python scalars; arrays
that a user creates with an explicit ``dtype=jnp.float32`` stay float32, and
``stabjax.simulate(..., dtype="float32")`` runs in single precision either way.
"""

import os

import jax

X64_ENV_VAR = "STABJAX_ENABLE_X64"


def _wants_x64() -> bool:
    return os.environ.get(X64_ENV_VAR, "1").strip().lower() not in {"0", "false", "no"}


if _wants_x64():
    jax.config.update("jax_enable_x64", True)


def x64_enabled() -> bool:
    """Whether JAX currently allows float64 arrays."""
    return bool(jax.config.jax_enable_x64)
