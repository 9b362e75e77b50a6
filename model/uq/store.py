"""The on-disk ensemble store: a directory that a run can be resumed from at any point.

This is the only module of the UQ layer that touches ensemble files (the model's own files go
through :mod:`model.io`). Layout of a store ``DIR``::

    DIR/design.json       what was planned: sizes, design, seed, bounds, preset, settings,
                          inflow (label + SHA-256), evaluate, package versions. Written last
                          at creation: its presence marks a complete store.
    DIR/design.npy        the design X, (planned, 8) float64, training rows then validation.
    DIR/inflow.npy        the MPA inflow waveform every sample ran with, (8193,). [mL/s]
    DIR/samples/00042.npz one record per completed sample: the record arrays plus a
                          ``metadata`` entry (JSON: id, role, parameters, wall time, worker),
                          so :func:`model.io.read_array_bundle` reads it too.
    DIR/failed/00042.json a failed sample: error text and traceback. Counted failed, never
                          dropped; only a retry (``retry_failed``) runs it again.
    DIR/.lock             held (``flock``) by the one run writing to the store.

Every file is written to a temporary name in its final directory, flushed to disk and then
renamed with ``os.replace``, which is atomic on POSIX file systems: a reader, or a run resumed
after a hard kill, sees a complete record or none. Temporary files (``.*.tmp``) left by a
killed run are removed when the store is next opened for writing. The state of a sample is
read from the file names alone: ``done`` if ``samples/ID.npz`` exists (whatever ``failed/``
says: a retry may have died between writing the record and removing the failure note),
``failed`` if only ``failed/ID.json`` exists, ``pending`` otherwise.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import json
import os
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FORMAT", "STATES", "EnsembleStore", "StoreError"]

#: Format tag written to design.json.
FORMAT = "pulmo-ensemble/1"

#: Sample states.
STATES = ("done", "failed", "pending")

_DESIGN_JSON = "design.json"
_DESIGN_NPY = "design.npy"
_INFLOW_NPY = "inflow.npy"
_LOCK = ".lock"
_TMP_SUFFIX = ".tmp"
#: Files a half-created store (killed before design.json) may hold; it is then re-created.
_CREATION_FILES = {_DESIGN_NPY, _INFLOW_NPY, _LOCK}
#: npz key of the per-sample JSON metadata (the convention of model.io.write_array_bundle).
METADATA_KEY = "metadata"


class StoreError(ValueError):
    """A store cannot be used as asked: not a store, created for another ensemble, or busy."""


def sha256_array(x: np.ndarray) -> str:
    """SHA-256 of an array's float64 little-endian bytes (shape included)."""
    a = np.ascontiguousarray(x, dtype="<f8")
    h = hashlib.sha256(repr(a.shape).encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same directory + os.replace)."""
    # A unique hidden name in the target directory (same file system, so os.replace is a
    # rename); os.open with 0o666 lets the umask set the permissions, unlike mkstemp's 0o600.
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}{_TMP_SUFFIX}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def _npy_bytes(x: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(x), allow_pickle=False)
    return buf.getvalue()


class EnsembleStore:
    """A store directory (see the module docstring). Cheap to construct; touches nothing.

    Parameters
    ----------
    path : str or Path
        The store directory.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock_fd: int | None = None

    # ----------------------------------------------------------------- paths and queries

    @property
    def samples_dir(self) -> Path:
        return self.path / "samples"

    @property
    def failed_dir(self) -> Path:
        return self.path / "failed"

    def exists(self) -> bool:
        """Whether a complete store (with design.json) is at ``path``."""
        return (self.path / _DESIGN_JSON).is_file()

    def check_creatable(self) -> None:
        """Refuse to create a store where something else lives. Writes nothing.

        Raises
        ------
        StoreError
            If ``path`` is a file, or a non-empty directory that is not a half-created store.
        """
        if self.path.exists() and not self.path.is_dir():
            raise StoreError(f"store {self.path} exists and is not a directory")
        if self.path.is_dir():
            extra = [p.name for p in self.path.iterdir()
                     if p.name not in _CREATION_FILES and not p.name.endswith(_TMP_SUFFIX)]
            if extra:
                raise StoreError(
                    f"{self.path} is not an ensemble store (no {_DESIGN_JSON}) and is not "
                    f"empty ({', '.join(sorted(extra)[:5])}); choose a new or empty --store")

    def read_spec(self) -> dict[str, Any]:
        """The contents of design.json.

        Raises
        ------
        StoreError
            If ``path`` holds no store or an unknown format.
        """
        if not self.exists():
            raise StoreError(f"{self.path} is not an ensemble store (no {_DESIGN_JSON})")
        spec = json.loads((self.path / _DESIGN_JSON).read_text())
        if spec.get("format") != FORMAT:
            raise StoreError(f"{self.path}: unknown store format {spec.get('format')!r}, "
                             f"expected {FORMAT!r}")
        return spec

    def read_design(self) -> NDArray[np.float64]:
        """The design X, (planned, d)."""
        return np.load(self.path / _DESIGN_NPY, allow_pickle=False)

    def read_inflow(self) -> NDArray[np.float64]:
        """The inflow waveform the samples run with. [mL/s]"""
        return np.load(self.path / _INFLOW_NPY, allow_pickle=False)

    def sample_name(self, sample_id: int, width: int) -> str:
        return f"{int(sample_id):0{width}d}"

    def _ids(self, directory: Path, suffix: str) -> set[int]:
        if not directory.is_dir():
            return set()
        out = set()
        for p in directory.iterdir():
            if p.suffix == suffix and not p.name.startswith(".") and p.stem.isdigit():
                out.add(int(p.stem))
        return out

    def done_ids(self) -> set[int]:
        """Ids with a record."""
        return self._ids(self.samples_dir, ".npz")

    def failed_ids(self) -> set[int]:
        """Ids with a failure note and no record."""
        return self._ids(self.failed_dir, ".json") - self.done_ids()

    def states(self, planned: int) -> dict[str, list[int]]:
        """Sample ids by state (ids outside ``range(planned)`` are ignored)."""
        done = {i for i in self.done_ids() if 0 <= i < planned}
        failed = {i for i in self.failed_ids() if 0 <= i < planned}
        pending = sorted(set(range(planned)) - done - failed)
        return {"done": sorted(done), "failed": sorted(failed), "pending": pending}

    # ----------------------------------------------------------------------- writing

    def create(self, spec: Mapping[str, Any], X: np.ndarray, inflow: np.ndarray) -> None:
        """Write a new store: design.npy, inflow.npy, then design.json (the commit marker).

        Raises
        ------
        StoreError
            See :meth:`check_creatable`.
        """
        self.check_creatable()
        self.path.mkdir(parents=True, exist_ok=True)
        _atomic_write(self.path / _DESIGN_NPY, _npy_bytes(np.asarray(X, dtype=float)))
        _atomic_write(self.path / _INFLOW_NPY, _npy_bytes(np.asarray(inflow, dtype=float)))
        (self.path / _LOCK).touch()
        text = json.dumps(dict(spec), indent=1, sort_keys=True) + "\n"
        _atomic_write(self.path / _DESIGN_JSON, text.encode())

    def acquire(self) -> None:
        """Take the store's write lock (released at :meth:`release` or process death).

        Raises
        ------
        StoreError
            If another live process holds it.
        """
        if self._lock_fd is not None:
            return
        fd = os.open(self.path / _LOCK, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(f"store {self.path} is being written by another run; wait for "
                             "it to finish or stop it") from None
        self._lock_fd = fd

    def release(self) -> None:
        """Release the write lock."""
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    @contextlib.contextmanager
    def locked(self) -> Iterator[EnsembleStore]:
        """Context manager: hold the lock and clean up temporary files of killed runs."""
        self.acquire()
        try:
            self.remove_temporary_files()
            yield self
        finally:
            self.release()

    def remove_temporary_files(self) -> int:
        """Delete ``.*.tmp`` files left by a killed run (call with the lock held).

        Returns
        -------
        int
            Number of files removed.
        """
        count = 0
        for d in (self.path, self.samples_dir, self.failed_dir):
            if d.is_dir():
                for p in d.glob(f".*{_TMP_SUFFIX}"):
                    with contextlib.suppress(FileNotFoundError):
                        p.unlink()
                        count += 1
        return count

    def write_sample(self, sample_id: int, width: int, record: Mapping[str, np.ndarray],
                     metadata: Mapping[str, Any]) -> Path:
        """Write one record atomically (compressed npz) and drop a stale failure note.

        Parameters
        ----------
        sample_id : int
        width : int
            Digits of the file name.
        record : mapping of str to ndarray
            Numeric arrays; names must be identifiers other than ``metadata``.
        metadata : mapping
            JSON-serialisable description of the sample.

        Returns
        -------
        Path
            The record file.
        """
        for name in record:
            if name == METADATA_KEY or not name.isidentifier():
                raise ValueError(f"record entry name {name!r} is reserved or not an identifier")
        buf = io.BytesIO()
        text = json.dumps(dict(metadata), sort_keys=True)
        np.savez_compressed(buf, **{METADATA_KEY: np.array(text)}, **dict(record))
        self.samples_dir.mkdir(exist_ok=True)
        path = self.samples_dir / f"{self.sample_name(sample_id, width)}.npz"
        _atomic_write(path, buf.getvalue())
        with contextlib.suppress(FileNotFoundError):
            (self.failed_dir / f"{self.sample_name(sample_id, width)}.json").unlink()
        return path

    def write_failure(self, sample_id: int, width: int, info: Mapping[str, Any]) -> Path:
        """Write one failure note atomically (JSON with ``error`` and ``traceback``)."""
        self.failed_dir.mkdir(exist_ok=True)
        path = self.failed_dir / f"{self.sample_name(sample_id, width)}.json"
        _atomic_write(path, (json.dumps(dict(info), indent=1, sort_keys=True) + "\n").encode())
        return path

    # ----------------------------------------------------------------------- reading

    def read_sample(self, sample_id: int, width: int,
                    fields: tuple[str, ...] | None = None
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """One record and its metadata."""
        path = self.samples_dir / f"{self.sample_name(sample_id, width)}.npz"
        with np.load(path, allow_pickle=False) as data:
            names = [k for k in data.files if k != METADATA_KEY]
            if fields is not None:
                missing = [f for f in fields if f not in names]
                if missing:
                    raise KeyError(f"{path} has no entries {missing}; it has {names}")
                names = list(fields)
            record = {k: data[k] for k in names}
            meta = json.loads(str(data[METADATA_KEY])) if METADATA_KEY in data.files else {}
        return record, meta

    def read_failure(self, sample_id: int, width: int) -> dict[str, Any]:
        """One failure note."""
        path = self.failed_dir / f"{self.sample_name(sample_id, width)}.json"
        return json.loads(path.read_text())
