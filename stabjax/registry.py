"""One name table for laws, systems and integrators: :class:`Registry`.

A registry maps names to classes. A name is one of

- a registered name (``"unicycle"``), added by :meth:`Registry.register`; registering a
  different class under a taken name is refused with a message naming both;
- an import path ``"package.module:ClassName"``, imported on first use;
- the name of an entry point of the registry's group (``stabjax.laws``, ``stabjax.systems``)
  declared by an installed package (``importlib.metadata.entry_points``), loaded on first use.

An entry may also be registered lazily as an import path (the method table: its stepper
modules are imported only when a method is asked for). This module imports no JAX, so a
spec checker or a help text can read the names without starting it.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
from collections.abc import Iterator, Mapping
from importlib import metadata


class RegistryError(KeyError, ValueError):
    """A name that names nothing loadable: a ``KeyError`` for ``in`` and a ``ValueError`` for callers."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def import_path(obj) -> str:
    """``"module:QualifiedName"`` of a class or function (the form a spec may name it by)."""
    return f"{obj.__module__}:{obj.__qualname__}"


def load_import_path(path: str):
    """The object an import path ``"package.module:Name"`` (or ``"package.module:Outer.Name"``) names.

    Args:
        path: the import path.

    Returns:
        The object.

    Raises:
        ValueError: the path is malformed, its module is not importable, or it has no such name.
    """
    module_name, sep, qualname = path.partition(":")
    if not sep or not module_name or not qualname or ":" in qualname:
        raise ValueError(f"{path!r} is not an import path 'package.module:ClassName'")
    try:
        obj = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name == module_name or module_name.startswith(f"{error.name}."):
            raise ValueError(f"{path!r}: no module named {error.name!r} on sys.path") from None
        raise ValueError(f"{path!r}: importing module {module_name!r} failed: {error}") from error
    except Exception as error:  # the user's module itself fails: say which, keep the cause chained
        raise ValueError(
            f"{path!r}: importing module {module_name!r} failed: {type(error).__name__}: {error}"
        ) from error
    for part in qualname.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{path!r}: module {module_name!r} has no attribute {qualname!r}") from None
    return obj


def source_digest(obj) -> str:
    """SHA-256 of the source of the module defining ``obj`` (``""`` where it has no readable source)."""
    module = inspect.getmodule(obj)
    try:
        source = inspect.getsource(module) if module is not None else ""
    except (OSError, TypeError):
        source = ""
    return hashlib.sha256(source.encode()).hexdigest() if source else ""


class Registry(Mapping):
    """name -> class, for one kind of thing (``"law"``, ``"system"``, ``"method"``).

    Iterating gives the registered names only (import paths and entry points resolved so far
    are remembered but not listed); indexing also resolves import paths and entry points.

    Args:
        kind: what the entries are, for messages (``"law"``).
        group: the entry-point group installed packages declare entries in, or ``None``.
        base: the class every entry must derive from, or ``None`` (no check).
    """

    def __init__(self, kind: str, group: str | None = None, base: type | None = None):
        self.kind = kind
        self.group = group
        self.base = base
        self._entries: dict[str, object] = {}  # name -> class, or the import path of one (lazy)
        self._resolved: dict[str, type] = {}  # import path or entry-point name -> class

    # -- registration ------------------------------------------------------------------
    def register(self, name: str, cls) -> None:
        """Add ``cls`` (a class, or a lazy import path string) under ``name``.

        The same class again (a module imported twice) is accepted; another class under a taken
        name is a ``ValueError`` naming both.
        """
        existing = self._entries.get(name)
        if existing is not None and _identity(existing) != _identity(cls):
            raise ValueError(
                f"{self.kind} name {name!r} is taken by {_identity(existing)}; choose another name for {_identity(cls)}"
            )
        self._entries[name] = cls

    def unregister(self, name: str) -> None:
        """Forget ``name`` (registered, import path or entry point); nothing when it is unknown."""
        self._entries.pop(name, None)
        self._resolved.pop(name, None)

    def pop(self, name: str, default=None):
        """The class under ``name``, forgotten afterwards (``default`` when there is none)."""
        value = self._entries.get(name, self._resolved.get(name, default))
        self.unregister(name)
        return value

    # -- lookup ------------------------------------------------------------------------
    def __getitem__(self, name: str):
        if not isinstance(name, str):
            raise RegistryError(f"{self.kind} must be named by a string, got {name!r}")
        entry = self._entries.get(name)
        if isinstance(entry, str):
            entry = self._entries[name] = self._checked(load_import_path(entry), repr(entry))
        if entry is not None:
            return entry
        if name in self._resolved:
            return self._resolved[name]
        if ":" in name:
            cls = self._checked(load_import_path(name), repr(name))
        else:
            point = self._entry_point(name)
            if point is None:
                raise RegistryError(self.unknown_message(name))
            cls = self._checked(point.load(), f"entry point {name!r} = {point.value!r} of group {self.group!r}")
        self._resolved[name] = cls
        return cls

    def resolve(self, name: str):
        """``self[name]``, with every failure a ``ValueError`` whose message says why."""
        try:
            return self[name]
        except RegistryError:
            raise
        except ValueError as error:
            raise RegistryError(str(error)) from None

    def __contains__(self, name) -> bool:
        try:
            self.resolve(name)
        except (KeyError, ValueError):
            return False
        return True

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def available(self) -> tuple[str, ...]:
        """Every name that can be asked for: registered ones, then installed entry points."""
        return tuple(self._entries) + tuple(n for n in self._entry_point_names() if n not in self._entries)

    def unknown_message(self, name: str) -> str:
        """The message for a name that names nothing."""
        return (
            f"unknown {self.kind} {name!r}; {self.kind}s are {sorted(self.available())}, "
            f"or an import path 'package.module:ClassName'"
        )

    # -- internals ---------------------------------------------------------------------
    def _checked(self, obj, where: str):
        if self.base is not None and not (isinstance(obj, type) and issubclass(obj, self.base)):
            raise RegistryError(
                f"{where} names {obj!r}, which is not a subclass of {self.base.__module__}.{self.base.__qualname__}"
            )
        return obj

    def _entry_points(self):
        return metadata.entry_points(group=self.group) if self.group else ()

    def _entry_point(self, name):
        return next((point for point in self._entry_points() if point.name == name), None)

    def _entry_point_names(self) -> tuple[str, ...]:
        return tuple(point.name for point in self._entry_points())


def _identity(entry) -> str:
    """``module.QualifiedName`` of a class, or the lazy import path itself, for comparing entries."""
    if isinstance(entry, str):
        return entry.replace(":", ".")
    return f"{entry.__module__}.{entry.__qualname__}"
