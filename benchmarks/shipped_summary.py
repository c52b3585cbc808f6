"""The verdict and certification counts of results files, as the table of docs/sweeps.md.

``python -m benchmarks.shipped_summary results/*.nc`` prints, per file: how many trajectories
got each status, how many were checked by certification, the checked arrivals (settled or
boundary) and the share of them certified, and the boundary share of the checked. With
``--markdown`` it prints one markdown row per file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def verdict_counts(dataset) -> dict:
    """Counts by status name, and the certification shares, of one results dataset."""
    status = dataset["status"]
    names = str(status.attrs["flag_meanings"]).split()
    codes = np.asarray(status.attrs["flag_values"]).tolist()
    values = np.asarray(status.values).ravel()
    counts = {name: int(np.sum(values == code)) for name, code in zip(names, codes, strict=True)}
    counts["total"] = int(np.sum(values >= 0))
    if "certified" in dataset:
        certified = np.asarray(dataset["certified"].values).ravel()
        checked = certified >= 0
        arrived = np.isin(values, [codes[names.index(n)] for n in ("settled", "boundary") if n in names])
        counts["checked"] = int(checked.sum())
        counts["checked_arrivals"] = int((checked & arrived).sum())
        counts["certified_arrivals"] = int((checked & arrived & (certified == 1)).sum())
        if "boundary" in names:
            counts["checked_boundary"] = int((checked & (values == codes[names.index("boundary")])).sum())
    return counts


def share(part: int, whole: int) -> str:
    return f"{part} of {whole} ({100.0 * part / whole:.1f} %)" if whole else "–"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--markdown", action="store_true", help="one markdown table row per file")
    args = parser.parse_args(argv)
    from stabjax.sweep import open_result

    for path in args.files:
        counts = verdict_counts(open_result(path))
        if args.markdown:
            statuses = ", ".join(
                f"{name} {counts[name]}"
                for name in ("settled", "in_tol", "boundary", "not_settled", "chattering", "diverged")
                if counts.get(name)
            )
            print(
                f"| {path.stem} | {counts['total']} | {statuses} | {counts.get('checked', 0)} | "
                f"{share(counts.get('certified_arrivals', 0), counts.get('checked_arrivals', 0))} | "
                f"{share(counts.get('checked_boundary', 0), counts.get('checked', 0))} |"
            )
        else:
            print(path, counts)


if __name__ == "__main__":
    main()
