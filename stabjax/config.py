"""Floating-point and device configuration: :func:`configure`.

stabjax computes in float64 by default: finite-time laws are non-Lipschitz at the origin,
and settling tolerances of 1e-6 or below are meaningless in float32 (its floor is
documented in ``docs/numerics.md``). JAX allows float64 only once the global flag
``jax_enable_x64`` is set.

``import stabjax`` calls ``configure()`` once with the defaults below; this is the only
configuration done at import time. Call ``stabjax.configure(...)`` yourself to choose
otherwise (the device count only before JAX has run anything):

- ``x64``: set ``jax_enable_x64`` (default ``True``; the environment variable
  ``STABJAX_ENABLE_X64=0`` makes the default ``False``). The flag changes only the
  *default* dtype of arrays built from Python scalars; ``simulate(..., dtype="float32")``
  runs in single precision either way.
- ``cpu_devices``: XLA runs one CPU computation on one thread, so stabjax asks JAX for one
  CPU device per core (``jax_num_cpu_devices``) and ``simulate`` shards each chunk over
  the local devices. ``"auto"`` (default; ``STABJAX_CPU_DEVICES`` overrides it) means one
  per core this process may run on; an integer chooses the count; ``1`` keeps a single
  device. Nothing is changed when the count was chosen already (``XLA_FLAGS`` with
  ``--xla_force_host_platform_device_count``, or ``jax_num_cpu_devices``) or when JAX's
  backends have started (JAX refuses the setting then; the devices in use are kept). It
  changes nothing on GPU backends.
"""

from __future__ import annotations

import os

import jax

X64_ENV_VAR = "STABJAX_ENABLE_X64"
CPU_DEVICES_ENV_VAR = "STABJAX_CPU_DEVICES"
_HOST_DEVICE_FLAG = "xla_force_host_platform_device_count"


def _env_x64() -> bool:
    return os.environ.get(X64_ENV_VAR, "1").strip().lower() not in {"0", "false", "no"}


def _cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _requested_cpu_devices(cpu_devices) -> int:
    if cpu_devices is None:
        cpu_devices = os.environ.get(CPU_DEVICES_ENV_VAR, "auto").strip().lower()
        source = CPU_DEVICES_ENV_VAR
    else:
        source = "cpu_devices"
    if cpu_devices == "auto":
        return _cpu_count()
    try:
        count = int(cpu_devices)
    except (TypeError, ValueError):
        raise ValueError(f"{source} must be 'auto' or a positive integer, got {cpu_devices!r}") from None
    if count < 1:
        raise ValueError(f"{source} must be 'auto' or a positive integer, got {cpu_devices!r}")
    return count


def set_cpu_devices(count: int) -> bool:
    """Ask JAX for ``count`` CPU devices; ``False`` (nothing changed) once its backends have started."""
    if _HOST_DEVICE_FLAG in os.environ.get("XLA_FLAGS", ""):
        return False
    try:
        jax.config.update("jax_num_cpu_devices", int(count))
    except RuntimeError:  # JAX: "should be updated before backends are initialized"
        return False
    return True


def configure(*, x64: bool | None = None, cpu_devices: int | str | None = None) -> None:
    """Set float64 and the CPU device count (see the module docstring for the defaults)."""
    jax.config.update("jax_enable_x64", _env_x64() if x64 is None else bool(x64))
    count = _requested_cpu_devices(cpu_devices)
    already_chosen = getattr(jax.config, "jax_num_cpu_devices", -1) not in (-1, None)
    if cpu_devices is None and already_chosen:
        return
    if count > 1 or cpu_devices is not None:
        set_cpu_devices(count)


def x64_enabled() -> bool:
    """Whether JAX currently allows float64 arrays."""
    return bool(jax.config.jax_enable_x64)
