"""The law registry: name → law class (``stabjax.registry.Registry``), filled as the law classes are defined.

A law class registers itself (``FeedbackLaw.__init_subclass__``) when it sets its own
``law_name`` and has ``defaults`` (a complete parameter set at which its theorem holds).
Specs, the command line, the audit, the labelled dataset and the plots read a law's
parameters, defaults, systems and promised horizon from the class found here. Beyond the
registered names, ``LAWS`` finds a law by import path (``"package.module:ClassName"``) and by
the name of an entry point of group ``stabjax.laws`` declared by an installed package
(``docs/extending.md``), so a law outside stabjax needs no edit of stabjax.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..registry import Registry

#: law name (or import path, or entry-point name) -> law class; ``base`` is set by ``laws.base``
LAWS = Registry("law", group="stabjax.laws")


def register(cls) -> None:
    """Add a law class under ``cls.law_name``; a different class under a taken name is an error."""
    LAWS.register(cls.law_name, cls)


def law_class(name: str):
    """The law class ``name`` names (registered, import path or entry point).

    Args:
        name: a registered law name, ``"package.module:ClassName"``, or an entry point's name.

    Returns:
        The class (a subclass of ``stabjax.laws.FeedbackLaw``).

    Raises:
        ValueError: the name names no law; the message says why and lists the laws.
    """
    return LAWS.resolve(name)


class _DefaultParameters(Mapping):
    """law name -> its default parameters, read from the classes (a live view of ``LAWS``)."""

    def __getitem__(self, name):
        return dict(LAWS[name].defaults or {})

    def __iter__(self):
        return iter(LAWS)

    def __len__(self):
        return len(LAWS)


#: law name -> {parameter: value} at which the law's theorem holds (the command line's defaults)
DEFAULT_PARAMETERS = _DefaultParameters()


def default_law(name: str, **overrides):
    """The law ``name`` at its default parameters, with some of them replaced or given.

    Args:
        name: as for :func:`law_class`.
        **overrides: parameter values; a law without ``defaults`` needs every parameter here.

    Returns:
        The law instance.
    """
    cls = law_class(name)
    names = cls.parameter_names()
    params = dict(cls.defaults or {})
    unknown = set(overrides) - set(names)
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {sorted(unknown)}; parameters are {sorted(names)}")
    params.update(overrides)
    missing = [p for p in names if p not in params]
    if missing:
        raise ValueError(f"{name}: give parameter(s) {missing} (the law has no defaults for them)")
    return cls(**params)
