"""Default parameters of every law in ``LAWS``: a point where the law's theorem holds.

Used by the command line when no ``--param`` is given. The unicycle values are those of the
figure the paper planned (``T = 2, ν = 0.5, κ1 = -0.5, κ2 = -0.1, l = 3, k1 = 10``) except
``k2 = 1, k3 = 5``: the figure's ``k2 = k3 = 5`` violate ``k3 > h(l, κ2, ν, k2) ≈ 202.4``
(``def.h``), while with ``k2 = 1`` the bound is ≈ 3.62.
"""

from __future__ import annotations

# gains found by the cascade study of docs/numerics.md: with them slider_homogeneous settles by 2T
# from the 1e-4 box on both systems (the paper gives no K5, K6; k6 = 64 is below K6(64))
_SLIDER = dict(T=2.0, kappa1=-0.25, kappa2=-0.1, mu=0.5, k1=4.0, k2=4.0, k3=4.0, k4=12.0, k5=64.0, k6=128.0)

#: law name -> {parameter: value}
DEFAULT_PARAMETERS = {
    "integrator_power": dict(kappa=-0.5, k=1.0),
    "di_g1": dict(kappa=-0.25, k1=1.0, k2=1.5),
    "di_g2": dict(kappa=-0.25, k1=1.0, k2=3.0),
    "di_desingularized": dict(kappa=-0.25, l=2.0, k1=1.0, k2=3.0),
    "di_modified": dict(nu=0.3, kappa=-0.2, l=3.0, k1=1.0, k2=5.0),
    "unicycle": dict(T=2.0, nu=0.5, kappa1=-0.5, kappa2=-0.1, l=3.0, k1=10.0, k2=1.0, k3=5.0),
    "slider": dict(_SLIDER),
    "slider_homogeneous": dict(_SLIDER),
}


def default_law(name: str, **overrides):
    """The law ``LAWS[name]`` at its default parameters, with some of them replaced."""
    from . import LAWS

    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; laws are {sorted(LAWS)}")
    params = dict(DEFAULT_PARAMETERS[name])
    unknown = set(overrides) - set(params)
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {sorted(unknown)}; parameters are {sorted(params)}")
    params.update(overrides)
    return LAWS[name](**params)
