"""The law registry: name → law class, filled as the law classes are defined.

A law class registers itself (``FeedbackLaw.__init_subclass__``) when it sets its own
``law_name`` and has ``defaults`` (a complete parameter set at which its theorem holds).
Specs, the command line, the audit, the labelled dataset and the plots read a law's
parameters, defaults, systems and promised horizon from the class found here. A new law
is one new module defining its class plus one import line in ``stabjax/laws/__init__.py``.
"""

from __future__ import annotations

from collections.abc import Mapping

#: law name -> law class
LAWS: dict[str, type] = {}


def register(cls) -> None:
    """Add a law class under ``cls.law_name``; a different class under a taken name is an error."""
    name = cls.law_name
    existing = LAWS.get(name)
    if existing is not None and (existing.__module__, existing.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ValueError(
            f"law name {name!r} is taken by {existing.__module__}.{existing.__qualname__}; "
            f"choose another law_name for {cls.__module__}.{cls.__qualname__}"
        )
    LAWS[name] = cls


def law_class(name: str):
    """The class registered as ``name`` (``ValueError`` naming the laws otherwise)."""
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; laws are {sorted(LAWS)}")
    return LAWS[name]


class _DefaultParameters(Mapping):
    """law name -> its default parameters, read from the classes (a live view of ``LAWS``)."""

    def __getitem__(self, name):
        return dict(LAWS[name].defaults)

    def __iter__(self):
        return iter(LAWS)

    def __len__(self):
        return len(LAWS)


#: law name -> {parameter: value} at which the law's theorem holds (the command line's defaults)
DEFAULT_PARAMETERS = _DefaultParameters()


def default_law(name: str, **overrides):
    """The law ``LAWS[name]`` at its default parameters, with some of them replaced."""
    cls = law_class(name)
    params = dict(cls.defaults)
    unknown = set(overrides) - set(params)
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {sorted(unknown)}; parameters are {sorted(params)}")
    params.update(overrides)
    return cls(**params)
