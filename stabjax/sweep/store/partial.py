"""The partial-results directory ``OUT.partial/`` of a resumable sweep: manifest, lock, chunks.

``manifest.json`` holds the spec digest, a digest of the stabjax source, the time the run first
started and, per finished chunk, the SHA-256 of its file. Each chunk file (``.npz``, written to
a temporary name, synced, then renamed) also records its own identity. A rerun loads a chunk
only when its checksum and identity match; a truncated, bit-flipped or foreign chunk (a file
copied over another) is recomputed with a warning naming it, the others are kept. A lock file
(``lock``: host and process id) keeps two runs from writing the same directory, from a run's
start until its output is in place; the lock of a process that no longer exists on this host is
taken over.

A directory is stabjax's only when its manifest says so (``written_by`` and the fields stabjax
writes; or a lock alone, a run that is starting). ``--restart`` takes the lock like any run, then
removes what stabjax wrote there (the chunk files the manifest lists, their temporary files, the
manifest), never a foreign file; a directory that still holds one is left, with a warning naming it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import time
import warnings
from pathlib import Path

import numpy as np

from ..._version import __version__
from ...output_files import OutputExistsError
from ..run.checkpoint import Checkpoint, now
from ..spec.checker import SpecError

MANIFEST = "manifest.json"
LOCK = "lock"
# 2: reexcited, tail_spans_switch; checksums, identities; 3: box chunks, encoded fields; 4: written_by
FORMAT_VERSION = 4
#: the manifest's ownership marker; format 3 manifests (before the marker) are recognised by their fields
WRITTEN_BY = "stabjax partial results"
_UNMARKED_FORMATS = (3,)
_MANIFEST_FIELDS = {"format": int, "spec_digest": str, "source_digest": str, "created": str, "chunks": dict}
#: a chunk name (``L0_00012``, ``L1_bisect_003``, ``L0_P00004_batch00002``): a file name, never a path
_CHUNK_NAME = re.compile(r"[A-Za-z0-9_-]+")
_IDENTITY = "_chunk_identity"


def source_digest(package_dir=None) -> str:
    """SHA-256 over the ``.py`` files of the stabjax package (relative path and bytes, in order).

    Chunks computed by one version of the simulator must not be mixed with chunks of
    another, even at the same ``__version__`` (an edited checkout), so the resume check
    hashes the source itself. ``package_dir`` defaults to the installed ``stabjax``.
    """
    if package_dir is None:
        package_dir = Path(__file__).resolve().parents[2]  # stabjax/, above sweep/store/
    package_dir = Path(package_dir)
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        relative = path.relative_to(package_dir).as_posix()
        if "__pycache__" in relative:
            continue
        digest.update(relative.encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class DamagedManifest(ValueError):
    """``manifest.json`` cannot be read: what stabjax wrote there can no longer be told from what it did not."""


def foreign_reason(path) -> str | None:
    """Why the existing directory ``path`` is not a stabjax partial-results directory (``None``: it is,
    or it is empty, or absent); :class:`DamagedManifest` when its manifest cannot be read."""
    path = Path(path)
    if path.is_symlink():
        return "it is a symbolic link"
    if not path.exists():
        return None
    if not path.is_dir():
        return "it is not a folder"
    names = {p.name for p in path.iterdir()}
    if not names:
        return None
    if MANIFEST not in names:
        if LOCK in names and names <= {LOCK, MANIFEST + ".tmp"} and PartialDirectory._holder(path / LOCK):
            return None  # a run that is starting: its lock, before its manifest
        return "no manifest.json"
    try:
        manifest = json.loads((path / MANIFEST).read_text())
    except (OSError, ValueError) as error:
        raise DamagedManifest(str(error)) from None
    return _manifest_problem(manifest)


def _manifest_problem(manifest) -> str | None:
    if not isinstance(manifest, dict):
        return "its manifest.json is not a JSON object"
    if manifest.get("written_by") != WRITTEN_BY and manifest.get("format") not in _UNMARKED_FORMATS:
        return "its manifest.json does not say stabjax wrote it"
    for key, kind in _MANIFEST_FIELDS.items():
        if not isinstance(manifest.get(key), kind):
            return f"its manifest.json has no {key} of the kind stabjax writes"
    if not all(isinstance(n, str) and _CHUNK_NAME.fullmatch(n) for n in manifest["chunks"]):
        return "its manifest.json lists chunks that are not stabjax chunk names"
    return None


def _write_json(path: Path, content: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as handle:
        handle.write(json.dumps(content, indent=1))
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


class PartialDirectory(Checkpoint):
    """An open, locked ``OUT.partial/``: load and save chunks, release the lock when done."""

    def __init__(self, path, spec, restart: bool = False):
        """Open (or create) the directory ``path`` for ``spec`` and take its lock.

        Args:
            path: the directory (``OUT.partial``).
            spec: the sweep's ``Spec`` (its digest is checked against the manifest's).
            restart: discard the unfinished run found there (only the files stabjax wrote), under the lock.

        Raises:
            OutputExistsError: ``path`` exists and is not stabjax's (nothing is touched).
            SpecError: another live run holds the lock, or the run there cannot be resumed.
        """
        self.path = Path(path)
        self.spec = spec
        try:
            reason = foreign_reason(self.path)
        except DamagedManifest as error:
            raise SpecError(
                spec.source,
                "(resume)",
                f"a readable {self.path / MANIFEST} (it is damaged: {error}); stabjax cannot tell which files "
                f"in {self.path} it wrote: look at them and remove the folder yourself, or write to another output",
            ) from None
        if reason is not None:
            raise OutputExistsError(
                f"{self.path} exists and is not a stabjax partial-results directory ({reason}); stabjax "
                "never removes what it did not write: choose another output"
            )
        self.created_here = not self.path.exists()
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            if restart:
                self._remove_own_files()
            self.manifest = self._open_manifest()
        except BaseException:
            self.release()
            raise

    @property
    def created(self) -> str:
        return self.manifest["created"]

    # -- lock ---------------------------------------------------------------------------
    def _lock(self):
        lock = self.path / LOCK
        me = {"host": socket.gethostname(), "pid": os.getpid()}
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                holder = self._holder(lock)
                if holder is not None and _alive(holder):
                    raise SpecError(self.spec.source, "(output)", locked_message(self.path, lock, holder)) from None
                lock.unlink(missing_ok=True)  # the lock of a dead process: take it over
                continue
            with os.fdopen(fd, "w") as handle:
                handle.write(json.dumps(me))
            self._lock_path = lock
            return
        raise SpecError(self.spec.source, "(output)", f"could not take the lock {lock}")

    @staticmethod
    def _holder(lock: Path):
        try:
            return json.loads(lock.read_text())
        except (OSError, ValueError):
            return None

    def release(self):
        lock = getattr(self, "_lock_path", None)
        if lock is not None:
            holder = self._holder(lock)
            if holder is not None and holder.get("pid") == os.getpid():
                lock.unlink(missing_ok=True)
            self._lock_path = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        discard = exc_type is not None and exc_type is not KeyboardInterrupt and self._nothing_finished()
        if discard:  # a run that failed before its first chunk leaves nothing behind (only what it created)
            (self.path / MANIFEST).unlink(missing_ok=True)
        self.release()
        if discard:
            try:
                self.path.rmdir()  # only if empty: never remove files stabjax did not write
            except OSError:
                pass

    def _remove_own_files(self) -> list:
        """Remove the chunk files the manifest lists, the temporary files of chunks being saved, and the
        manifest (never the lock: it is held); returns the names of the other files, left where they are."""
        manifest_path = self.path / MANIFEST
        try:
            listed = json.loads(manifest_path.read_text()).get("chunks", {})
        except (OSError, ValueError, AttributeError):
            listed = {}
        for name in listed:
            if _CHUNK_NAME.fullmatch(str(name)):
                (self.path / f"{name}.npz").unlink(missing_ok=True)
        for path in self.path.iterdir():  # a save interrupted between its write and its rename
            if path.name.endswith(".npz.tmp") and _CHUNK_NAME.fullmatch(path.name[: -len(".npz.tmp")]):
                path.unlink(missing_ok=True)
        for file in (MANIFEST, MANIFEST + ".tmp"):
            (self.path / file).unlink(missing_ok=True)
        self.manifest = {"chunks": {}}
        left = sorted(p.name for p in self.path.iterdir() if p.name != LOCK)
        if left:
            warnings.warn(
                f"{self.path}: kept {', '.join(left)}: not written by stabjax (not in its manifest), so not "
                "removed; the folder stays",
                stacklevel=4,
            )
        return left

    def remove(self) -> None:
        """The output is in place: remove what stabjax wrote here, the lock last, and the folder if empty."""
        left = self._remove_own_files()
        self.release()
        if not left:
            try:
                self.path.rmdir()
            except OSError:  # a file appeared after the listing: it stays, and so does the folder
                pass

    def finished_bytes(self) -> dict:
        """Size in bytes of each finished chunk's file, by chunk name."""
        sizes = {}
        for name in self.manifest["chunks"]:
            try:
                sizes[name] = (self.path / f"{name}.npz").stat().st_size
            except OSError:
                continue
        return sizes

    def _nothing_finished(self) -> bool:
        return self.created_here and self.manifest_or_none() is not None and not self.manifest["chunks"]

    def manifest_or_none(self):
        return getattr(self, "manifest", None)

    # -- manifest -------------------------------------------------------------------------
    def _open_manifest(self) -> dict:
        spec, path = self.spec, self.path / MANIFEST
        source = source_digest()
        discard = (
            f"run again with --restart (library: sweep_to_file(..., restart=True)) to discard "
            f"{self.path}, or write to another output"
        )
        if path.exists():
            try:
                manifest = json.loads(path.read_text())
                if not isinstance(manifest, dict):
                    raise ValueError("not a JSON object")
            except (OSError, ValueError) as error:
                raise SpecError(
                    spec.source, "(resume)", f"a readable {path} (it is damaged: {error}); {discard}"
                ) from None
            if manifest.get("spec_digest") != spec.digest() or manifest.get("format") != FORMAT_VERSION:
                raise SpecError(
                    spec.source,
                    "(resume)",
                    f"a spec matching the unfinished run in {self.path} (it was started from "
                    f"{manifest.get('spec_file')!r} with a different content or format); {discard}",
                )
            if manifest.get("source_digest") != source:
                raise SpecError(
                    spec.source,
                    "(resume)",
                    f"the stabjax source that wrote the unfinished run in {self.path} (started "
                    f"{manifest.get('created')} by stabjax {manifest.get('stabjax_version', '?')}, source "
                    f"{str(manifest.get('source_digest'))[:12]}; this one is {__version__}, source "
                    f"{source[:12]}): its chunks may have been computed by a different simulator; {discard}",
                )
            manifest.setdefault("chunks", {})
            return manifest
        manifest = {
            "written_by": WRITTEN_BY,
            "format": FORMAT_VERSION,
            "spec_digest": spec.digest(),
            "spec_file": spec.source,
            "stabjax_version": __version__,
            "source_digest": source,
            "created": now(),
            "chunks": {},
        }
        _write_json(path, manifest)
        return manifest

    # -- chunks ---------------------------------------------------------------------------
    def load(self, name: str, identity: str, fields) -> dict | None:
        """The arrays of chunk ``name`` when present, intact and of this identity; else ``None``."""
        path = self.path / f"{name}.npz"
        if not path.exists():
            return None
        expected = self.manifest["chunks"].get(name)
        problem = None
        if expected is None:
            problem = "it is not recorded in the manifest"
        elif _file_digest(path) != expected:
            problem = "its checksum does not match the manifest (truncated or altered)"
        else:
            try:
                with np.load(path) as data:
                    arrays = {k: data[k] for k in data.files}
            except Exception as error:  # noqa: BLE001 - any unreadable chunk is recomputed
                problem = f"it cannot be read ({type(error).__name__}: {error})"
            else:
                found = str(arrays.pop(_IDENTITY, ""))
                if found != identity:
                    problem = f"it holds chunk {found or '?'} instead"
                elif set(arrays) != set(fields):
                    problem = "its fields differ"
                else:
                    return arrays
        warnings.warn(f"recomputing chunk {path}: {problem}", stacklevel=3)
        return None

    def save(self, name: str, identity: str, arrays: dict) -> None:
        path = self.path / f"{name}.npz"
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as handle:
            np.savez(handle, **arrays, **{_IDENTITY: np.array(identity)})
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        self.manifest["chunks"][name] = _file_digest(path)
        _write_json(self.path / MANIFEST, self.manifest)


def locked_message(path: Path, lock: Path, holder: dict) -> str:
    """Who holds ``lock``, since when, and how to tell a live run from a stale lock."""
    try:
        age = time.time() - lock.stat().st_mtime
        since = f", taken {age / 3600:.1f} h ago" if age >= 3600 else f", taken {age / 60:.0f} min ago"
    except OSError:
        since = ""
    host, pid = holder.get("host"), holder.get("pid")
    where = "on another host" if host != socket.gethostname() else "on this host"
    return (
        f"a run that another process holds ({host}, pid {pid}{since}): {path} is locked by it; wait for it to "
        f"finish or write to another output. If no stabjax sweep runs as pid {pid} on {host} ({where}: the lock "
        f"of a machine that went away, or a pid now reused by another program), remove {lock} and run again"
    )


def _alive(holder: dict) -> bool:
    if holder.get("host") != socket.gethostname():
        return True  # another machine's process: cannot tell, assume it runs
    try:
        os.kill(int(holder.get("pid", -1)), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError):
        return True
    return True
