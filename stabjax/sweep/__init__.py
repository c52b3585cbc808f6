"""Gain sweeps: spec files, chunked resumable runs, the labelled dataset, basin measures.

``run_sweep(spec)`` returns the ``xarray.Dataset`` described in ``docs/DATASET.md``;
``sweep_to_file(spec, out)`` writes it (resuming from ``OUT.partial/``), as
``stabjax sweep SPEC -o OUT`` does; ``open_result(path)`` reads one back.

Sub-packages by job: ``spec`` (read and check a spec file), ``plan`` (points, initial
conditions, chunks, memory), ``sampling`` (refinement, sequential sampling), ``run`` (execute
chunks here or on Dask), ``measures`` (the ``Measure`` interface, the measures a sweep writes), ``store`` (partial
directory, NetCDF, Zarr); ``api`` runs them end to end.
"""

from .api import partial_path, run_sweep, sweep_to_file
from .measures.base import Context, Measure, Output
from .measures.basin import basin_radius_from_grid
from .measures.registry import register_measure, unregister_measure
from .measures.statistics import wilson_interval
from .plan.sweep_plan import plan_sweep
from .run.execution import execute
from .spec.checker import SpecError
from .spec.sweep_spec import Spec, load_spec, parse_spec
from .store.dataset import build_dataset
from .store.files import OutputExistsError, check_output, is_stabjax_result, is_zarr, open_result, write_dataset
from .store.partial import source_digest

__all__ = [
    "Context",
    "Measure",
    "Output",
    "OutputExistsError",
    "Spec",
    "SpecError",
    "basin_radius_from_grid",
    "build_dataset",
    "check_output",
    "execute",
    "is_zarr",
    "load_spec",
    "is_stabjax_result",
    "open_result",
    "parse_spec",
    "partial_path",
    "plan_sweep",
    "register_measure",
    "run_sweep",
    "source_digest",
    "sweep_to_file",
    "unregister_measure",
    "wilson_interval",
    "write_dataset",
]
