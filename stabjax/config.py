"""Floating-point and device configuration, chosen by the caller: :func:`configure`.

stabjax computes in float64 by default: finite-time laws are non-Lipschitz at the origin,
and settling tolerances of 1e-6 or below are meaningless in float32 (its floor is
documented in ``docs/numerics.md``). JAX allows float64 only once the global flag
``jax_enable_x64`` is set, and that flag belongs to the whole program, so importing stabjax
sets nothing: a library user opts in with one line before building any array::

    import stabjax
    stabjax.configure()  # float64 on, one JAX CPU device per core

(``jax.config.update("jax_enable_x64", True)`` is enough for float64 alone). Without either,
``simulate(..., dtype="float64")`` (the default dtype) raises ``ValueError`` naming the call.
The command line, the sweep runner and its Dask workers call :func:`configure_defaults`,
which applies the defaults unless this process called :func:`configure` already.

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
#: what to call for float64, in every message that asks for it
X64_CALL = 'stabjax.configure(x64=True) or jax.config.update("jax_enable_x64", True)'

_configured = False  # whether this process called configure()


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
    """Ask JAX for ``count`` CPU devices.

    Args:
        count: the number of XLA CPU devices.

    Returns:
        ``False`` (nothing changed) when ``XLA_FLAGS`` chose the count or JAX's backends have started.
    """
    if _HOST_DEVICE_FLAG in os.environ.get("XLA_FLAGS", ""):
        return False
    try:
        jax.config.update("jax_num_cpu_devices", int(count))
    except RuntimeError:  # JAX: "should be updated before backends are initialized"
        return False
    return True


def configure(*, x64: bool | None = None, cpu_devices: int | str | None = None) -> None:
    """Set JAX's float64 flag and CPU device count for this process (the module docstring gives the defaults).

    Args:
        x64: turn ``jax_enable_x64`` on or off; ``None``: on unless ``STABJAX_ENABLE_X64=0``.
        cpu_devices: ``"auto"`` (one per core), a positive integer, or ``None`` (``STABJAX_CPU_DEVICES``,
            else ``"auto"``, and nothing changed where the count was chosen already).

    Returns:
        None.
    """
    global _configured
    count = _requested_cpu_devices(cpu_devices)  # validate before changing anything
    jax.config.update("jax_enable_x64", _env_x64() if x64 is None else bool(x64))
    _configured = True
    already_chosen = getattr(jax.config, "jax_num_cpu_devices", -1) not in (-1, None)
    if cpu_devices is None and already_chosen:
        return
    if count > 1 or cpu_devices is not None:
        set_cpu_devices(count)


def configure_defaults() -> None:
    """:func:`configure` with its defaults, unless this process configured stabjax already.

    The command line, the sweep runner and its Dask workers call it before building any array,
    so that they compute as documented whatever imported them; a library user's own
    :func:`configure` call is kept.
    """
    if not _configured:
        configure()


def x64_enabled() -> bool:
    """Whether JAX currently allows float64 arrays."""
    return bool(jax.config.jax_enable_x64)


def require_x64(what: str, alternative: str = "") -> None:
    """Raise ``ValueError`` naming the call that enables float64 when JAX does not allow it.

    Args:
        what: what asked for float64, for the message (e.g. ``"dtype='float64'"``).
        alternative: a way around it to name as well (e.g. ``"pass dtype='float32'"``).

    Returns:
        None.
    """
    if not x64_enabled():
        rest = f", or {alternative}" if alternative else ""
        raise ValueError(f"{what} needs float64: call {X64_CALL} first (importing stabjax sets no JAX flag){rest}")
