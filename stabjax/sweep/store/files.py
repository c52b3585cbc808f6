"""Results files: their names, the output rules of ``stabjax.output_files`` applied to them, the
Zarr completeness marker, and reading back with errors that name the file."""

from __future__ import annotations

import warnings
from pathlib import Path

import xarray as xr

from ...output_files import (
    OutputExistsError,
    is_stabjax_dataset,
    write_netcdf,
    write_output,
)
from ...output_files import (
    check_output as check_any_output,
)
from ...output_files import (
    replace_output as replace_any_output,
)

#: results file suffixes: NetCDF (h5netcdf) and Zarr
OUTPUT_SUFFIXES = (".nc", ".zarr")
#: the Zarr group attribute written last, when every variable of the store is in place
COMPLETE = "stabjax_complete"
WHAT = "results file"


def is_zarr(path) -> bool:
    return str(path).rstrip("/").endswith(".zarr")


def is_stabjax_result(path) -> bool:
    """Whether ``path`` holds a results file stabjax wrote (its ``stabjax_version`` attribute)."""
    return is_stabjax_dataset(path)


def check_output(path, overwrite: bool = False) -> None:
    """Refuse an output of another format, a link, an existing one unless ``overwrite``, and never
    one stabjax did not write (``OutputExistsError`` naming the path)."""
    suffix = Path(str(path).rstrip("/")).suffix
    if suffix not in OUTPUT_SUFFIXES:
        raise OutputExistsError(
            f"output {path}: the name must end in .nc (NetCDF) or .zarr (Zarr), got {suffix or 'no suffix'!r}"
        )
    check_any_output(path, overwrite, is_stabjax_result, WHAT)


def replace_output(written, path, overwrite: bool) -> None:
    """Rename a finished ``written`` file or store to ``path``, replacing only a stabjax result."""
    check_output(path, overwrite)
    replace_any_output(written, path, overwrite, is_stabjax_result, WHAT)


def mark_complete(group) -> None:
    """Mark an open Zarr group complete: every variable is written (then its metadata is consolidated)."""
    group.attrs[COMPLETE] = True


def write_dataset(dataset: xr.Dataset, path, overwrite: bool = False):
    """Write to a temporary name next to ``path``, then rename (a partial file never looks complete).

    An existing ``path`` is replaced only with ``overwrite`` and only when it is a stabjax result
    (:func:`check_output`); a foreign file or folder is never touched. NetCDF is encoded in memory
    and its size checked against the free disk space before anything is written.
    """
    check_output(path, overwrite)
    if not is_zarr(path):
        return write_netcdf(dataset, path, overwrite=overwrite, is_ours=is_stabjax_result, what=WHAT)

    def write(written):
        import zarr

        dataset.to_zarr(written, mode="w", consolidated=False)
        mark_complete(zarr.open_group(written, mode="r+"))
        zarr.consolidate_metadata(written)

    return write_output(path, write, overwrite=overwrite, is_ours=is_stabjax_result, what=WHAT)


def open_result(path, load: bool = True) -> xr.Dataset:
    """Read a sweep result written by ``stabjax sweep`` (NetCDF or Zarr), loaded into memory
    (``load=False``: a Zarr store stays lazy, for results larger than memory).

    A Zarr store without its completeness marker (an interrupted or copied ``.OUT.zarr.writing``)
    is refused with ``ValueError``; the marker is not among the returned attributes.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(path)
    if not is_zarr(path) and path.is_dir():
        raise ValueError(f"{path}: a folder, not a results file (NetCDF .nc, or a Zarr store ending in .zarr)")
    try:
        if is_zarr(path):
            with warnings.catch_warnings():  # an unconsolidated store is an incomplete one: said below
                warnings.filterwarnings("ignore", "Failed to open Zarr store with consolidated", RuntimeWarning)
                dataset = xr.open_zarr(path)
        else:
            with xr.open_dataset(path, engine="h5netcdf") as dataset:
                return dataset.load()
    except Exception as error:  # noqa: BLE001 - whatever the engines raise, the user needs the file named
        raise ValueError(f"{path}: not a readable stabjax results file ({type(error).__name__}: {error})") from None
    if not dataset.attrs.pop(COMPLETE, False):
        dataset.close()
        raise ValueError(
            f"{path}: an incomplete Zarr store (no {COMPLETE!r} marker: its sweep was interrupted or it was "
            "copied while being written); run the sweep again to finish it"
        )
    return dataset.load() if load else dataset
