"""Wall time of each shipped sweep before issue 19 and now, in one run, alternating old and new.

    python -m benchmarks.sweep_walltime                      # the reduced variants (REDUCED), ~tens of minutes
    python -m benchmarks.sweep_walltime --full --only unicycle_t0 unicycle_gains
    python -m benchmarks.sweep_walltime --markdown benchmarks/results/sweep_walltime.md --json ....json

Issue 19 asks that each shipped sweep, with its certification, escalation and verdict, take at most
2x the wall time it took before (``OLD_COMMIT``, the last commit before that work). Both are run here
on the same machine under the same load: the old source is checked out into a ``git worktree``
(``--old-tree``, made once), and each (spec, variant) is run once per round with old and new
alternating and the order swapped every round, each as a fresh process (``stabjax sweep`` in
effect: JAX start-up, compilation, the sweep and its file), so that neither side has the other's
compiled functions or a warmer machine. Each side runs the spec as its own tree ships it (the same
text but for keys added since, such as unicycle_paper's ``certify_levels``), written to a temporary
file; the reduced variants keep each spec's structure (axes, step, horizon, certification rule) with
fewer initial states or refinement levels (``REDUCED``). Wall time is what the issue names; the
process CPU time (user + system of the child) is printed beside it because on a shared machine it
moves less with the load, and the 1-minute load average at each start is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the last commit before issue 19's work on the simulator (35287c5, the IN_TOL and BOUNDARY codes, is
#: its first); the shipped specs are the same at both
OLD_COMMIT = "eee704f"
SPECS = ("unicycle_t0", "unicycle_paper_refined", "unicycle_paper", "double_integrator", "slider", "unicycle_gains")
#: the documented reduced variants: (section, key) -> value, the rest of the spec as shipped
REDUCED = {
    "unicycle_t0": {("initial_conditions", "count"): 32, ("integration", "certify"): 32},  # all, as shipped
    "unicycle_paper_refined": {("initial_conditions", "refine"): 1},
    # one batch of 256 states per point, the κ2 = -0.2 plane (36 of 72 points)
    "unicycle_gains": {("initial_conditions", "count"): 256, ("sweep", "kappa2"): "[-0.2]"},
    "unicycle_paper": {("initial_conditions", "resolution"): 8},
    "double_integrator": {("initial_conditions", "resolution"): 5},
    "slider": {("initial_conditions", "count"): 2},
}

RUNNER = """
import json, sys, time
import stabjax
stabjax.configure()
from stabjax.simulation import compile_count
from stabjax.sweep import sweep_to_file
start = time.perf_counter()
sweep_to_file(sys.argv[1], sys.argv[2], overwrite=True)
print(json.dumps({"sweep_s": time.perf_counter() - start, "compiles": compile_count()}))
"""


def override(text: str, section: str, key: str, value) -> str:
    """``text`` (a spec) with ``key = value`` in ``[section]`` (the key must be there already)."""
    header = re.search(rf"(?m)^\[{re.escape(section)}\]\s*$", text)
    if header is None:
        raise ValueError(f"no [{section}] in the spec")
    end = re.compile(r"(?m)^\[").search(text, header.end())
    stop = end.start() if end else len(text)
    body, count = re.subn(rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {value}", text[header.end() : stop], count=1)
    if not count:
        raise ValueError(f"no {key} in [{section}]")
    return text[: header.end()] + body + text[stop:]


def spec_text(name: str, full: bool, tree: Path = ROOT) -> str:
    """The spec ``name`` as ``tree`` ships it (each side runs its own: the new one may carry keys, such as
    ``certify_levels``, that the old code refuses), reduced unless ``full``."""
    text = (tree / "sweeps" / f"{name}.toml").read_text()
    if not full:
        for (section, key), value in REDUCED[name].items():
            text = override(text, section, key, value)
    return text


def old_tree(commit: str, path: Path) -> Path:
    """A worktree of ``commit`` at ``path`` (made when missing; checked to be at that commit)."""
    if not path.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), commit], check=True)
    head = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    wanted = subprocess.run(["git", "-C", str(ROOT), "rev-parse", commit], capture_output=True, text=True, check=True)
    if head.stdout.strip() != wanted.stdout.strip():
        raise SystemExit(f"{path} is at {head.stdout.strip()[:7]}, not {commit}")
    return path


def run_once(tree: Path, spec: Path, out: Path) -> dict:
    """One sweep in a fresh process on the source of ``tree``: wall and CPU seconds, compilations, load."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", RUNNER, str(spec), str(out)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode:
        raise SystemExit(f"{tree}: {spec.name} failed:\n{done.stderr[-3000:]}")
    inner = json.loads(done.stdout.strip().splitlines()[-1])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "load_1min": load, **inner}


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"
    )


def markdown(rows, meta) -> str:
    lines = [
        f"Machine: {meta['machine']}. Old: {meta['old']} (before issue 19), new: {meta['new']}. "
        f"{meta['variant']} variants, {meta['rounds']} round(s), old and new alternating; "
        f"started {meta['started']} UTC, 1-minute load {meta['load_min']:.1f}-{meta['load_max']:.1f} at the starts.",
        "",
        "| sweep | old wall | new wall | new/old wall | old CPU | new CPU | new/old CPU | compilations old, new |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, runs in rows.items():
        old = min(runs["old"], key=lambda r: r["wall_s"])
        new = min(runs["new"], key=lambda r: r["wall_s"])
        old_cpu = min(r["cpu_s"] for r in runs["old"])
        new_cpu = min(r["cpu_s"] for r in runs["new"])
        lines.append(
            f"| {name} | {old['wall_s']:.1f} s | {new['wall_s']:.1f} s | **{new['wall_s'] / old['wall_s']:.2f}** | "
            f"{old_cpu:.1f} s | {new_cpu:.1f} s | {new_cpu / old_cpu:.2f} | {old['compiles']}, {new['compiles']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", default=OLD_COMMIT, help="the commit before issue 19 (default %(default)s)")
    parser.add_argument("--old-tree", type=Path, default=Path(tempfile.gettempdir()) / "stabjax_pre19")
    parser.add_argument("--new-tree", type=Path, default=ROOT, help="the new source (default: this checkout)")
    parser.add_argument("--full", action="store_true", help="the shipped sizes instead of REDUCED")
    parser.add_argument("--only", nargs="+", choices=SPECS, default=list(SPECS))
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--keep", type=Path, help="copy each new-side result to KEEP/NAME.nc (make_figures reuses it)")
    args = parser.parse_args(argv)
    trees = {"old": old_tree(args.old, args.old_tree), "new": args.new_tree}
    commits = {
        side: subprocess.run(
            ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        for side, tree in trees.items()
    }
    dirty = subprocess.run(
        ["git", "-C", str(args.new_tree), "status", "--porcelain", "stabjax"], capture_output=True, text=True
    )
    if dirty.stdout.strip():
        commits["new"] += " + uncommitted changes"
    started = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    rows = {}
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for number in range(args.rounds):
            for index, name in enumerate(args.only):
                order = ("old", "new") if (number + index) % 2 == 0 else ("new", "old")
                for side in order:
                    spec = work / side / f"{name}.toml"
                    spec.parent.mkdir(exist_ok=True)
                    spec.write_text(spec_text(name, args.full, trees[side]))
                    result = run_once(trees[side], spec, work / f"{name}_{side}.nc")
                    if side == "new" and args.keep:
                        args.keep.mkdir(parents=True, exist_ok=True)
                        shutil.copyfile(work / f"{name}_{side}.nc", args.keep / f"{name}.nc")
                    rows.setdefault(name, {"old": [], "new": []})[side].append(result)
                    print(
                        f"{name:24s} {side}: wall {result['wall_s']:7.1f} s, CPU {result['cpu_s']:7.1f} s, "
                        f"{result['compiles']} compilations, load {result['load_1min']:.1f}",
                        flush=True,
                    )
    loads = [r["load_1min"] for runs in rows.values() for side in runs.values() for r in side]
    meta = dict(
        machine=machine(),
        old=commits["old"],
        new=commits["new"],
        variant="full" if args.full else "reduced (benchmarks/sweep_walltime.py REDUCED)",
        rounds=args.rounds,
        started=started,
        load_min=min(loads),
        load_max=max(loads),
    )
    table = markdown(rows, meta)
    print(table)
    if args.markdown:
        args.markdown.write_text(table)
    if args.json:
        args.json.write_text(json.dumps({"meta": meta, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
