"""A spec's law and system names: resolved through the registries, and where laws come from.

A spec names a law or system by a registered name, an import path ``"package.module:ClassName"``
or an installed entry point's name (``stabjax.registry``). Laws from outside stabjax are
recorded in the results files by import path and source digest (``law_source``, ``law_digest``).
"""

from __future__ import annotations

from ...laws import LAWS
from ...registry import import_path
from ...registry import source_digest as module_digest


def resolve_name(check, key, name, registry):
    """The class a spec's law or system names; ``SpecError`` naming the key and why otherwise."""
    if not isinstance(name, str):
        check.fail(key, f"a {registry.kind} name or import path 'package.module:ClassName', got {name!r}")
    try:
        return registry.resolve(name)
    except ValueError as error:
        check.fail(key, f"a {registry.kind} name, import path 'package.module:ClassName' or entry point: {error}")


def law_provenance(spec) -> dict:
    """``law_source`` (import paths) and ``law_digest`` (SHA-256 of each one's module source) of the
    spec's laws from outside stabjax, joined by ", "; empty when every law is stabjax's own."""
    classes = [LAWS[law] for law in spec.laws]
    outside = [cls for cls in classes if not cls.__module__.startswith("stabjax.")]
    if not outside:
        return {}
    return {
        "law_source": ", ".join(import_path(cls) for cls in outside),
        "law_digest": ", ".join(module_digest(cls) for cls in outside),
    }
