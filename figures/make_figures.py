"""Regenerate every figure: ``python figures/make_figures.py [--force] [--only STEM ...]``.

1. The paper's planned unicycle figure (``figures/paper_unicycle.py``) → ``figures/paper_unicycle.png``.
2. The unicycle's excess over s + T from s = T/2 (``figures/unicycle_t0_excess.py``, Definition
   ``epsilontoujours``) → ``figures/unicycle_t0_excess.png``.
3. For every spec ``sweeps/STEM.toml``: run the sweep with ``stabjax.sweep`` into
   ``results/STEM.nc`` (kept and reused unless ``--force``), then draw it into
   ``figures/STEM.png`` with the plot kind chosen from the dataset's dimensions
   (``stabjax.plots.choose_kind``); a grid of initial states with swept parameters also
   gets its basin map (``figures/STEM_basin.png``). The sampled-loop specs (:data:`SAMPLING`) get their
   own figures: the ultimate bound against Ts (``scaling``), the practical settling time against Ts,
   the share inside tol over Ts and a gain, and the Pareto figure of settling time against peak control.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from stabjax import plots  # noqa: E402

#: which parameter point the basin map of a spec shows (default: the first values)
BASIN_SELECTION = {
    "unicycle_paper": {"k3": 5.0, "kappa2": -0.1},  # the paper's figure gains
    "double_integrator": {"law": "di_g1", "kappa": -0.2, "k2": 5.0},  # where di_g1 does not settle
}

#: specs with three swept dimensions: one gain-plane figure per value of the first, (x, y) the others
FACETS = {
    "unicycle_gains": ("kappa2", "k3", "k2"),
    "double_integrator": ("law", "kappa", "k2"),
    "slider": ("law", "k6", "T"),
}

#: the sampled-loop specs: (figure suffix, plot kind, options) each
SAMPLING = {
    "di_sampling": (
        ("", "scaling", {"x": "sample_period", "hue": "noise", "sel": {"k1": 2.0, "k2": 2.0}}),
        (
            "_settling",
            "scaling",
            {"x": "sample_period", "y": "practical_settling_time", "hue": "k1", "sel": {"noise": 0.0, "k2": 2.0}},
        ),
        (
            "_fraction",
            "fraction",
            {"x": "sample_period", "y": "k1", "measure": "in_tol", "sel": {"noise": 1e-4, "k2": 1.0}},
        ),
        ("_pareto", "pareto", {"sel": {"sample_period": 0.008, "noise": 0.0}}),
    ),
    "unicycle_sampling": (
        ("", "scaling", {"x": "sample_period", "hue": "noise"}),
        ("_settling", "scaling", {"x": "sample_period", "y": "practical_settling_time", "hue": "noise"}),
    ),
}

#: the fraction a spec's gain planes show (default: the basin fraction within the horizon)
MEASURE = {
    "unicycle_gains": "settled_by_horizon",  # thm:unicycle_LFTS_1: settled by T
    "unicycle_t0": "settled_by_horizon",  # settled within T of the start time t0
}


def sweep_figures(spec_path: Path, force: bool) -> list[Path]:
    from stabjax.sweep import open_result, sweep_to_file

    stem = spec_path.stem
    result = ROOT / "results" / f"{stem}.nc"
    result.parent.mkdir(exist_ok=True)
    if force or not result.exists():
        print(f"sweep {spec_path.name} -> {result.relative_to(ROOT)}", flush=True)
        sweep_to_file(spec_path, result, overwrite=True)
    ds = open_result(result)
    kind = plots.choose_kind(ds)
    if stem in SAMPLING:
        return [
            Path(plots.save_figure(plots.plot(ds, kind, **options), ROOT / "figures" / f"{stem}{suffix}.png"))
            for suffix, kind, options in SAMPLING[stem]
        ]
    if stem in FACETS:
        facet, x, y = FACETS[stem]
        written = [
            plots.save_figure(
                plots.basin_fraction_map(ds, x=x, y=y, sel={facet: value}, measure=MEASURE.get(stem, "basin")),
                ROOT / "figures" / f"{stem}_{facet}{_label(value)}.png",
            )
            for value in ds[facet].values.tolist()
        ]
    else:
        written = [plots.save_figure(plots.plot(ds, kind), ROOT / "figures" / f"{stem}.png")]
    if kind != "basin" and ds.attrs.get("ic_kind") == "grid":
        written.append(
            plots.save_figure(
                plots.basin_map(ds, sel=BASIN_SELECTION.get(stem)), ROOT / "figures" / f"{stem}_basin.png"
            )
        )
    return [Path(p) for p in written]


def _label(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--force", action="store_true", help="re-run sweeps whose results exist")
    parser.add_argument("--only", nargs="*", default=None, help="spec stems (or 'paper', 'unicycle_t0_excess') to make")
    args = parser.parse_args(argv)
    wanted = set(args.only) if args.only else None
    if wanted is None or "paper" in wanted:
        import paper_unicycle

        paper_unicycle.main(["paper_unicycle", str(ROOT / "figures" / "paper_unicycle.png")])
    if wanted is None or "unicycle_t0_excess" in wanted:
        import unicycle_t0_excess

        unicycle_t0_excess.main(["unicycle_t0_excess", str(ROOT / "figures" / "unicycle_t0_excess.png")])
    for spec in sorted((ROOT / "sweeps").glob("*.toml")):
        if wanted is not None and spec.stem not in wanted:
            continue
        for path in sweep_figures(spec, args.force):
            print(f"wrote {path.relative_to(ROOT)}", flush=True)


if __name__ == "__main__":
    import stabjax

    stabjax.configure()  # float64 and one CPU device per core: importing stabjax sets no JAX flag
    main()
