"""Results files: their names, refusing to replace what stabjax did not write, disk space,
writing under a temporary name and renaming, reading back with errors that name the file."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

import xarray as xr


def is_zarr(path) -> bool:
    return str(path).rstrip("/").endswith(".zarr")


class OutputExistsError(ValueError):
    """The output path exists and may not be replaced (names the path and what to do)."""


def is_stabjax_result(path) -> bool:
    """Whether ``path`` holds a results file stabjax wrote (its ``stabjax_version`` attribute)."""
    path = Path(path)
    try:
        if is_zarr(path):
            with xr.open_zarr(path) as dataset:
                return "stabjax_version" in dataset.attrs
        if not path.is_file():
            return False
        with xr.open_dataset(path, engine="h5netcdf") as dataset:
            return "stabjax_version" in dataset.attrs
    except Exception:  # noqa: BLE001 - anything unreadable is not ours
        return False


#: results file suffixes: NetCDF (h5netcdf) and Zarr
OUTPUT_SUFFIXES = (".nc", ".zarr")


def check_output(path, overwrite: bool = False) -> None:
    """Refuse an output of another format, an existing one unless ``overwrite``, and never one stabjax did not write."""
    path = Path(path)
    if Path(str(path).rstrip("/")).suffix not in OUTPUT_SUFFIXES:
        raise OutputExistsError(
            f"output {path}: the name must end in .nc (NetCDF) or .zarr (Zarr), "
            f"got {Path(str(path).rstrip('/')).suffix or 'no suffix'!r}"
        )
    if not path.exists():
        return
    if not overwrite:
        raise OutputExistsError(
            f"output {path} exists; choose another output or pass --overwrite "
            "(library: overwrite=True) to replace a stabjax result"
        )
    if not is_stabjax_result(path):
        raise OutputExistsError(
            f"output {path} exists and is not a stabjax result file; stabjax never "
            "replaces what it did not write: choose another output"
        )


def require_disk_space(path, needed: int, what: str) -> None:
    """``OSError`` (ENOSPC, naming ``path``) when the folder of ``path`` has less than ``needed`` bytes free.

    Checked before writing: HDF5 does not always survive a full disk (a segfault in the final write
    was seen), so stabjax refuses before it starts rather than hoping the library fails cleanly.
    """
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free < needed:
        raise OSError(
            errno.ENOSPC,
            f"not enough disk space for {what}: about {needed / 2**20:.1f} MiB "
            f"needed, {free / 2**20:.1f} MiB free in {folder}",
            str(path),
        )


#: slack on a size estimate before writing (HDF5/Zarr metadata, attributes, coordinates)
DISK_SLACK = 1.2
DISK_MARGIN = 16 * 2**20


def write_dataset(dataset: xr.Dataset, path, overwrite: bool = False):
    """Write to a temporary name next to ``path``, then rename (a partial file never looks complete).

    An existing ``path`` is replaced only with ``overwrite`` and only when it is a stabjax result
    (:func:`check_output`); a foreign file or folder is never touched.
    """
    path = Path(path)
    check_output(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.writing")
    require_disk_space(path, int(dataset.nbytes * DISK_SLACK) + DISK_MARGIN, "the results file")
    if tmp.exists():  # a previous write of ours that was interrupted
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    if is_zarr(path):
        dataset.to_zarr(tmp, mode="w")
    else:
        dataset.to_netcdf(tmp, engine="h5netcdf")
    replace_output(tmp, path, overwrite)


def replace_output(written, path, overwrite: bool) -> None:
    """Rename a finished ``written`` file or store to ``path``, replacing only a stabjax result."""
    path = Path(path)
    check_output(path, overwrite)
    if is_zarr(path) and path.exists():
        shutil.rmtree(path)
    os.replace(written, path)


def open_result(path, load: bool = True) -> xr.Dataset:
    """Read a sweep result written by ``stabjax sweep`` (NetCDF or Zarr), loaded into memory
    (``load=False``: a Zarr store stays lazy, for results larger than memory)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(path)
    if not is_zarr(path) and path.is_dir():
        raise ValueError(f"{path}: a folder, not a results file (NetCDF .nc, or a Zarr store ending in .zarr)")
    try:
        if is_zarr(path):
            dataset = xr.open_zarr(path)
            return dataset.load() if load else dataset
        with xr.open_dataset(path, engine="h5netcdf") as dataset:
            return dataset.load()
    except Exception as error:  # noqa: BLE001 - whatever the engines raise, the user needs the file named
        raise ValueError(f"{path}: not a readable stabjax results file ({type(error).__name__}: {error})") from None
