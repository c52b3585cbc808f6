"""The checkpoint interface: finished batches kept by name, so that a rerun resumes.

``store.partial.PartialDirectory`` keeps them in ``OUT.partial/``; ``NoCheckpoint`` keeps
nothing (``run_sweep`` without a partial directory).
"""

from __future__ import annotations

import abc
import datetime


def now() -> str:
    """The current UTC time, to the second, in ISO 8601."""
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


class Checkpoint(abc.ABC):
    """Finished batches by name; a context manager held while the sweep runs."""

    @property
    @abc.abstractmethod
    def created(self) -> str:
        """When the run first started (a resumed run keeps its first start)."""

    @abc.abstractmethod
    def load(self, name: str, identity: str, fields) -> dict | None:
        """The arrays saved under ``name``, or ``None`` (never saved, damaged, or another identity)."""

    @abc.abstractmethod
    def save(self, name: str, identity: str, arrays: dict) -> None:
        """Keep ``arrays`` under ``name``."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        return False


class NoCheckpoint(Checkpoint):
    """Nothing kept: every batch is computed."""

    def __init__(self):
        self._created = now()

    @property
    def created(self) -> str:
        return self._created

    def load(self, name: str, identity: str, fields) -> dict | None:
        return None

    def save(self, name: str, identity: str, arrays: dict) -> None:
        pass
