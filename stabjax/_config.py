"""Floating-point configuration.

stabjax computes in float64 by default: finite-time laws are non-Lipschitz at the
origin, and settling tolerances of 1e-6 or below are meaningless in float32 (its floor
is documented in ``docs/numerics.md``). JAX only allows float64 once the global flag
``jax_enable_x64`` is set, so importing stabjax sets it, unless the environment
variable ``STABJAX_ENABLE_X64=0`` is present.

The flag changes only the *default* dtype of arrays built from Python scalars; arrays
that a user creates with an explicit ``dtype=jnp.float32`` stay float32, and
``stabjax.simulate(..., dtype="float32")`` runs in single precision either way.

CPU cores: XLA runs one CPU computation on one thread, so stabjax asks JAX for one CPU
device per core (``jax_num_cpu_devices``) and ``simulate`` shards each chunk of
trajectories over the local devices. This is done only when stabjax is imported before
JAX has started its backends and nobody chose a device count already (``XLA_FLAGS`` with
``--xla_force_host_platform_device_count``, or ``jax_num_cpu_devices``); set
``STABJAX_CPU_DEVICES=1`` to keep a single CPU device, or to a number to choose it.
It changes nothing on GPU backends, and unsharded user code still runs on device 0.
"""

import os

import jax

X64_ENV_VAR = "STABJAX_ENABLE_X64"
CPU_DEVICES_ENV_VAR = "STABJAX_CPU_DEVICES"


def _wants_x64() -> bool:
    return os.environ.get(X64_ENV_VAR, "1").strip().lower() not in {"0", "false", "no"}


if _wants_x64():
    jax.config.update("jax_enable_x64", True)


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # private API moved: do not guess
        return True


def _configure_cpu_devices():
    requested = os.environ.get(CPU_DEVICES_ENV_VAR, "auto").strip().lower()
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    if getattr(jax.config, "jax_num_cpu_devices", None) not in (-1, None) or _backends_started():
        return
    if requested == "auto":
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    else:
        try:
            count = int(requested)
        except ValueError:
            raise ValueError(f"{CPU_DEVICES_ENV_VAR} must be 'auto' or a positive integer, got {requested!r}") from None
    if count > 1:
        jax.config.update("jax_num_cpu_devices", count)


_configure_cpu_devices()


def x64_enabled() -> bool:
    """Whether JAX currently allows float64 arrays."""
    return bool(jax.config.jax_enable_x64)
