"""The rules every file stabjax writes follows (sweep results, ``simulate --trajectory``, figures).

An existing output is refused unless ``overwrite``, and even then replaced only when stabjax wrote it
(a results or trajectory file by its ``stabjax_version`` attribute, a figure by the creator metadata
that :func:`figure_metadata` puts in it); a symbolic link at the output is never written through nor
replaced; the file is written under a temporary name next to it (``.NAME.writing``), then renamed, so
a half-written file never carries the output's name. Disk space is checked before writing, against
an estimate or (NetCDF) the exact size: HDF5 does not always survive a full disk.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path

from ._version import __version__


class OutputExistsError(ValueError):
    """The output path exists and may not be replaced (names the path and what to do)."""


def writing_path(path) -> Path:
    """The temporary name an output is written under before it is renamed to ``path``."""
    path = Path(str(path).rstrip("/"))
    return path.with_name(f".{path.name}.writing")


def check_output(path, overwrite: bool, is_ours, what: str = "output") -> None:
    """Refuse a link at ``path``, an existing ``path`` unless ``overwrite``, and one ``is_ours(path)`` denies.

    Args:
        path: the output.
        overwrite: whether an existing output stabjax wrote may be replaced.
        is_ours: ``callable(path) -> bool``: whether the existing ``path`` is a file of this kind that
            stabjax wrote; ``None``: any existing file may be replaced (the library's ``save_figure``).
        what: what the output is, for the messages ("results file", "trajectory file", "figure").

    Raises:
        OutputExistsError: naming the path and what to do.
    """
    path = Path(str(path).rstrip("/"))
    if path.is_symlink():
        raise OutputExistsError(
            f"{what} {path} is a symbolic link (to {os.readlink(path)}); stabjax never writes through "
            "a link nor replaces one: give the real path or another name"
        )
    if not path.exists():
        return
    if not overwrite:
        raise OutputExistsError(
            f"{what} {path} exists; choose another output or pass --overwrite "
            f"(library: overwrite=True) to replace a {what} stabjax wrote"
        )
    if is_ours is not None and not is_ours(path):
        raise OutputExistsError(
            f"{what} {path} exists and is not a {what} stabjax wrote; stabjax never "
            "replaces what it did not write: choose another output"
        )


def remove_written(written) -> None:
    """Remove a temporary ``.NAME.writing`` file or store (ours by its name), if it is there."""
    written = Path(written)
    if written.is_dir() and not written.is_symlink():
        shutil.rmtree(written)
    else:
        written.unlink(missing_ok=True)


def replace_output(written, path, overwrite: bool, is_ours, what: str = "output") -> None:
    """Rename the finished ``written`` file or store to ``path``, checked again just before (:func:`check_output`)."""
    path = Path(str(path).rstrip("/"))
    check_output(path, overwrite, is_ours, what)
    if path.is_dir():  # a Zarr store of ours: a rename cannot replace a non-empty folder
        shutil.rmtree(path)
    os.replace(written, path)


def write_output(path, write, *, overwrite: bool, is_ours, what: str = "output") -> Path:
    """Write an output by ``write(temporary_path)``, then rename it to ``path``.

    Args:
        path: the output.
        write: ``callable(Path)`` that writes the whole output to the path it is given.
        overwrite, is_ours, what: as in :func:`check_output`, checked before and again at the rename.

    Returns:
        ``path``. On any failure the temporary file is removed and the error raised; ``path`` is untouched.
    """
    path = Path(str(path).rstrip("/"))
    check_output(path, overwrite, is_ours, what)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = writing_path(path)
    remove_written(written)  # a previous write of ours that was interrupted
    try:
        write(written)
        replace_output(written, path, overwrite, is_ours, what)
    except BaseException:
        remove_written(written)
        raise
    return path


# -- disk space -----------------------------------------------------------------------------------------

#: slack on a size estimate (metadata, attributes, coordinates, chunk headers): 20 %
DISK_SLACK = 1.2
#: headroom left free on the disk on top of what is written: proportional to the size (DISK_SLACK) plus this
DISK_MARGIN = 64 * 2**10


def require_disk_space(path, needed: int, what: str) -> None:
    """``OSError`` (ENOSPC, naming ``path``) when the folder of ``path`` has less than ``needed`` bytes free."""
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free < needed:
        raise OSError(
            errno.ENOSPC,
            f"not enough disk space for {what}: about {_size(needed)} needed, {_size(free)} free in {folder}",
            str(path),
        )


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 2**10:.0f} KiB"


def write_bytes_synced(path, data) -> None:
    """Write ``data`` to ``path`` with plain file I/O (a full disk is an ``OSError``), synced."""
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def write_netcdf(dataset, path, *, overwrite: bool, is_ours, what: str) -> Path:
    """Write ``dataset`` as NetCDF-4 (h5netcdf) to ``path`` by the rules of :func:`write_output`.

    The file is encoded in memory first, so its exact size is known and checked against the free
    disk space, and HDF5 never writes to the disk: a disk that fills anyway fails the plain write
    with ``OSError`` and the temporary file is removed.
    """
    check_output(path, overwrite, is_ours, what)
    image = _netcdf_image(dataset)
    require_disk_space(path, image.nbytes + DISK_MARGIN, f"the {what} ({_size(image.nbytes)})")
    return write_output(
        path, lambda written: write_bytes_synced(written, image), overwrite=overwrite, is_ours=is_ours, what=what
    )


def _netcdf_image(dataset) -> memoryview:
    """The NetCDF-4 bytes of ``dataset``, encoded in memory."""
    try:
        import dask
    except ModuleNotFoundError:
        return memoryview(dataset.to_netcdf(engine="h5netcdf")).cast("B")
    # with a Dask client active, xarray would take a cluster-wide lock named after the file, which an
    # in-memory image has not: the arrays are in memory already, so encode them in this thread
    with dask.config.set(scheduler="synchronous"):
        return memoryview(dataset.to_netcdf(engine="h5netcdf")).cast("B")


# -- recognising what stabjax wrote ---------------------------------------------------------------------


def is_stabjax_dataset(path) -> bool:
    """Whether ``path`` is a NetCDF file or Zarr store stabjax wrote (its ``stabjax_version`` attribute)."""
    import xarray as xr

    path = Path(path)
    try:
        if str(path).rstrip("/").endswith(".zarr"):
            with xr.open_zarr(path) as dataset:
                return "stabjax_version" in dataset.attrs
        if not path.is_file():
            return False
        with xr.open_dataset(path, engine="h5netcdf") as dataset:
            return "stabjax_version" in dataset.attrs
    except Exception:  # noqa: BLE001 - anything unreadable is not ours
        return False


#: who made a figure, as its metadata says (PNG ``Software``, PDF and SVG ``Creator``)
FIGURE_CREATOR = f"stabjax {__version__}"


def figure_metadata(extension: str) -> dict:
    """The ``metadata`` of ``Figure.savefig`` that marks a figure as stabjax's (see :func:`is_stabjax_figure`)."""
    return {"Software" if extension.lower().lstrip(".") == "png" else "Creator": FIGURE_CREATOR}


def is_stabjax_figure(path) -> bool:
    """Whether ``path`` is a PNG, PDF or SVG file whose creator metadata names stabjax."""
    path = Path(path)
    if not path.is_file():
        return False
    extension = path.suffix.lower()
    try:
        with open(path, "rb") as handle:
            if extension == ".png":
                return _png_software(handle).startswith(b"stabjax ")
            if extension == ".pdf":  # the document information dictionary, written near the end
                if handle.read(5) != b"%PDF-":
                    return False
                handle.seek(max(0, path.stat().st_size - 2**18))
                return re.search(rb"/Creator \(stabjax ", handle.read()) is not None
            if extension == ".svg":
                head = handle.read(2**16).decode("utf-8", "replace")
                return re.search(r"<dc:creator>\s*<cc:Agent>\s*<dc:title>stabjax ", head) is not None
    except OSError:
        return False
    return False


def _png_software(handle) -> bytes:
    """The ``Software`` text of a PNG (``b""`` when it has none or is not a PNG), read up to its image data."""
    if handle.read(8) != b"\x89PNG\r\n\x1a\n":
        return b""
    while True:
        header = handle.read(8)
        if len(header) < 8:
            return b""
        length, kind = int.from_bytes(header[:4], "big"), header[4:]
        if kind in (b"IDAT", b"IEND"):
            return b""
        data = handle.read(length)
        handle.read(4)  # CRC
        if kind == b"tEXt":
            key, _, text = data.partition(b"\0")
            if key == b"Software":
                return text
