"""``stabjax audit LAW [SYSTEM]``: the numerical homogeneity audit of a law's closed loop, per phase."""

from __future__ import annotations

import click

from .. import homogeneity
from ..laws import default_law
from ._errors import translate_errors


def parse_parameters(pairs) -> dict:
    """``("k1=2", "kappa=-0.25")`` -> ``{"k1": 2.0, "kappa": -0.25}``; bad pairs raise ``ValueError``."""
    parameters = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--param {pair!r}: expected name=value")
        try:
            parameters[name] = float(text)
        except ValueError:
            raise ValueError(f"--param {name}: {text!r} is not a number") from None
    return parameters


@click.command()
@click.argument("law_name", metavar="LAW")
@click.argument("system_name", metavar="[SYSTEM]", required=False)
@click.option(
    "--param",
    "-p",
    "pairs",
    multiple=True,
    metavar="NAME=VALUE",
    help="law parameter (repeatable); the others keep the law's defaults",
)
@click.option("--samples", "n_samples", default=1000, show_default=True, help="random (x, λ) pairs per phase")
@click.option("--seed", default=0, show_default=True, help="seed of the random draws")
@click.option("--rtol", default=1e-8, show_default=True, help="relative tolerance on F_i(Λx) = λ^{κ+r_i} F_i(x)")
@translate_errors
def command(law_name, system_name, pairs, n_samples, seed, rtol):
    """Audit the homogeneity of LAW closed on SYSTEM (default: its homogeneous approximation).

    LAW and SYSTEM are registered names, import paths package.module:ClassName or entry points
    (docs/extending.md).

    Prints, per phase, the measured degree of each component with its spread and the
    verdict, then the hypotheses of the law's theorem (law.theory()).
    """
    law = default_law(law_name, **parse_parameters(pairs))
    report = homogeneity.audit_law(law, system_name, n_samples=n_samples, seed=seed, rtol=rtol)
    click.echo(str(report))
    click.echo("")
    click.echo(str(law.theory()))
