"""The sweep package's rooms and interfaces: arrows one way between its sub-packages, no ``hasattr``
dispatch, and every sampling strategy giving the same result whatever order an executor finishes
its batches in."""

import ast
from pathlib import Path

import pytest
from _sweep_fakes import fake_simulate
from test_refine import SLICE
from test_sequential import SEQUENTIAL
from test_streaming import assert_same_result
from test_sweep_spec import GOOD, write

from stabjax.sweep import load_spec, plan_sweep, run_sweep
from stabjax.sweep.run.batch import run_batch
from stabjax.sweep.run.checkpoint import NoCheckpoint
from stabjax.sweep.run.execution import execute
from stabjax.sweep.run.executor import Executor
from stabjax.sweep.sampling.select import strategy_for
from stabjax.sweep.store.dataset import build_dataset
from stabjax.sweep.store.memory import MemorySink

SWEEP = Path(__file__).resolve().parents[1] / "stabjax" / "sweep"
#: the sub-packages in the order data flows; each may import only the ones before it
ORDER = ("spec", "plan", "measures", "sampling", "run", "store")

#: GOOD in 12 chunks
CHUNKED = GOOD.replace("periods = 1", "periods = 1\nchunk_size = 25")
RAYS = CHUNKED.replace(
    'kind = "grid"\ncoordinates = ["x2", "x3"]\nranges = [[-0.5, 0.5], [-0.5, 0.5]]\nresolution = 5',
    'kind = "rays"\ndirections = [[0, 1, 0], [1, 0, 0]]\nradii = [0.01, 0.1, 1.0]\nbisection_steps = 3',
)
#: two parameter points, so that units of different points are in flight at once
SLICE_TWO_POINTS = SLICE.replace("k3 = 5.0\n", "").replace(
    "[initial_conditions]", "[sweep]\nk3 = [4.0, 6.0]\n[initial_conditions]"
)


def _sweep_imports(path: Path) -> set:
    """The sweep sub-packages a module under ``stabjax/sweep/`` imports (function-level imports too)."""
    room = path.relative_to(SWEEP).parts[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 2 and node.module:
            found.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.level == 1 and room not in ORDER:
            found.add((node.module or "").split(".")[0])
    return found - {room}


def test_sub_packages_import_only_the_ones_before_them():
    modules = [p for p in SWEEP.rglob("*.py") if p.parent != SWEEP and "__pycache__" not in p.parts]
    assert len(modules) > 20
    backwards = {}
    for path in modules:
        room = path.relative_to(SWEEP).parts[0]
        later = {other for other in _sweep_imports(path) if other in ORDER[ORDER.index(room) :]}
        if later:
            backwards[str(path.relative_to(SWEEP))] = sorted(later)
    assert backwards == {}
    # and the rule is read: the executor imports the sampling interface, the Zarr sink the sink interface
    assert "sampling" in _sweep_imports(SWEEP / "run" / "executor.py")
    assert "run" in _sweep_imports(SWEEP / "store" / "zarr_output.py")


def test_init_files_only_re_export():
    for path in SWEEP.rglob("__init__.py"):
        body = ast.parse(path.read_text()).body
        kinds = {type(node).__name__ for node in body}
        assert kinds <= {"Expr", "ImportFrom", "Assign"}, path  # docstring, imports, __all__


def test_no_hasattr_dispatch_in_the_sweep_path():
    offenders = [str(p.relative_to(SWEEP)) for p in SWEEP.rglob("*.py") if "hasattr(" in p.read_text()]
    assert offenders == []


class LatestFirst(Executor):
    """Keeps four batches in flight and finishes the latest submitted first (a cluster's order)."""

    capacity = 4

    def __init__(self, plan):
        self.plan, self.pending, self.finished = plan, [], []

    def submit(self, batch):
        self.pending.append(batch)

    def next_done(self):
        batch = self.pending.pop()
        self.finished.append(batch.name)
        return batch, run_batch(self.plan, batch, fake_simulate)

    def description(self):
        return "latest first"


@pytest.mark.parametrize(
    "text, strategy",
    [
        (GOOD, "UniformChunks"),
        (SLICE_TWO_POINTS, "AdaptiveRefinement"),
        (SEQUENTIAL, "SequentialSampling"),
        (RAYS, "UniformChunks"),
    ],
)
def test_every_strategy_gives_the_in_process_result_in_any_order(tmp_path, text, strategy):
    spec = write(tmp_path, text)
    plan = plan_sweep(load_spec(spec))
    assert type(strategy_for(plan)).__name__ == strategy
    executor = LatestFirst(plan)
    result = execute(plan, sink=MemorySink(plan), executor=executor, checkpoint=NoCheckpoint())
    in_order = sorted(executor.finished)
    assert executor.finished != in_order or len(in_order) == 1  # the order was not the submission order
    assert_same_result(run_sweep(spec, simulate=fake_simulate), build_dataset(result))


def test_check_counts_the_batches_of_each_strategy(tmp_path):
    def tasks(text):
        plan = plan_sweep(load_spec(write(tmp_path, text)))
        return strategy_for(plan).tasks(plan)[0]

    assert tasks(CHUNKED) == 12  # 12 parameter points x 25 states in chunks of 25
    assert tasks(SLICE_TWO_POINTS) == 2 * 3  # two points, levels 0, 1, 2
    assert tasks(SEQUENTIAL) == 3 * 32  # three points, 4000 states in batches of 128 (the last of 32)
