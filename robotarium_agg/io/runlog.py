"""Crash-safe per-step run logs.

A :class:`RunLog` keeps the last few hundred steps in memory and writes them to
``<dir>/chunk_00000.npz``, ``chunk_00001.npz``, ... as it goes (each file written to a temporary
name and renamed, so a file on disk is always whole).  ``meta.json`` is written when the log
opens, so an interrupted run (Ctrl-C, crash, a killed job) leaves everything up to its last chunk
readable with :func:`load_log`; closing the log (also on an exception, via ``with``) flushes the
rest and records whether the run completed.

Without a directory the log lives in memory only (tests, short runs).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.errors import LogError, ShapeError

__all__ = ["LoadedLog", "RunLog", "json_default", "load_log", "write_json"]


class RunLog:
    """Append-only log of per-step arrays.

    Parameters
    ----------
    directory : path, optional
        Where chunks go; ``None`` keeps everything in memory.
    meta : mapping
        JSON-serializable description of the run (config, seed, gains, ...).
    chunk_steps : int
        Steps per chunk file.
    prefix : str
        Put before the file names (``<prefix>meta.json``, ``<prefix>chunk_00000.npz``), so that
        a log can share a folder with other files (a testbed run writes into its working
        directory).
    """

    def __init__(self, directory: str | os.PathLike[str] | None = None, *,
                 meta: Mapping[str, Any] | None = None, chunk_steps: int = 200,
                 prefix: str = "") -> None:
        self.directory = None if directory is None else Path(directory)
        self.prefix = str(prefix)
        self.meta: dict[str, Any] = dict(meta or {})
        self.chunk_steps = int(chunk_steps)
        self._buf: dict[str, list[NDArray[Any]]] = {}
        self._mem: dict[str, list[NDArray[Any]]] = {}
        self._n_chunks = 0
        self._steps = 0
        self._closed = False
        if self.directory is not None:
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
                for old in self.directory.glob(f"{self.prefix}chunk_*.npz"):
                    old.unlink()
            except OSError as exc:
                raise LogError(f"directory: cannot create run log at {self.directory}: {exc}") from exc
            self._write_meta(completed=False)

    @property
    def steps(self) -> int:
        """Steps appended so far."""
        return self._steps

    def append(self, **fields: Any) -> None:
        """Append one step: every call must give the same field names."""
        if self._closed:
            raise LogError("append: the log is closed")
        if self._buf and set(fields) != set(self._buf):
            raise ShapeError(f"fields: expected {sorted(self._buf)}, got {sorted(fields)}")
        for k, v in fields.items():
            self._buf.setdefault(k, []).append(np.array(v, copy=True))
        self._steps += 1
        if len(next(iter(self._buf.values()))) >= self.chunk_steps:
            self.flush()

    def flush(self) -> None:
        """Write the buffered steps (to a chunk file, or to the in-memory store)."""
        if not self._buf or not next(iter(self._buf.values())):
            return
        stacked = {k: np.stack(v) for k, v in self._buf.items()}
        if self.directory is None:
            for k, v in stacked.items():
                self._mem.setdefault(k, []).append(v)
        else:
            path = self.directory / f"{self.prefix}chunk_{self._n_chunks:05d}.npz"
            tmp = path.with_suffix(".tmp.npz")
            try:
                np.savez(tmp, **stacked)  # type: ignore[arg-type]
                os.replace(tmp, path)
            except OSError as exc:
                raise LogError(f"cannot write {path}: {exc}") from exc
        self._n_chunks += 1
        self._buf = {k: [] for k in self._buf}

    def close(self, *, completed: bool = True, summary: Mapping[str, Any] | None = None) -> None:
        """Flush, and record in ``meta.json`` whether the run completed (and a summary)."""
        if self._closed:
            return
        self.flush()
        if summary is not None:
            self.meta["summary"] = dict(summary)
        if self.directory is not None:
            self._write_meta(completed=completed)
        self._closed = True

    def arrays(self) -> dict[str, NDArray[Any]]:
        """Everything logged so far, stacked over steps (first axis = step)."""
        self.flush()
        if self.directory is None:
            return {k: np.concatenate(v) for k, v in self._mem.items()}
        return load_log(self.directory, prefix=self.prefix).arrays

    def _write_meta(self, *, completed: bool) -> None:
        assert self.directory is not None
        meta = dict(self.meta, completed=completed, steps=self._steps, chunks=self._n_chunks)
        path = self.directory / f"{self.prefix}meta.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(meta, indent=2, default=json_default))
        os.replace(tmp, path)

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close(completed=exc_type is None)


class LoadedLog:
    """A run log read back from disk: ``meta`` (dict) and ``arrays`` (field -> stacked array).

    ``bad_chunks`` lists the chunk files that could not be read (truncated, corrupt, other
    fields, NaN poses); their steps are missing from ``arrays`` (the logged ``t`` shows the
    gap). ``problems`` says the same as sentences naming each file and what was wrong.
    """

    def __init__(self, meta: dict[str, Any], arrays: dict[str, NDArray[Any]],
                 bad_chunks: list[str] | None = None, problems: list[str] | None = None) -> None:
        self.meta = meta
        self.arrays = arrays
        self.bad_chunks = list(bad_chunks or [])
        self.problems = list(problems or [])

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.arrays[key]

    def __contains__(self, key: str) -> bool:
        return key in self.arrays


def load_log(directory: str | os.PathLike[str], *, prefix: str = "") -> LoadedLog:
    """Read every whole chunk of a run log (an interrupted run included).

    A chunk that cannot be read (a truncated or corrupt file, fields other than the first
    readable chunk's, NaN/inf poses) is skipped with a :class:`RuntimeWarning` naming it, and
    listed in ``bad_chunks`` and ``problems``; the rest of the log stays readable. A missing or
    broken ``<prefix>meta.json`` raises :class:`~robotarium_agg.core.errors.LogError`.
    """
    d = Path(directory)
    meta_path = d / f"{prefix}meta.json"
    if not meta_path.exists():
        raise LogError(f"directory: expected a run log with {meta_path.name}, got {d}")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise LogError(f"{meta_path}: expected JSON, got unreadable text ({exc})") from exc
    parts: dict[str, list[NDArray[Any]]] = {}
    bad: list[str] = []
    problems: list[str] = []

    def skip(path: Path, why: str) -> None:
        bad.append(f"{path.name} ({why})")
        problems.append(f"{path.name}: {why}; skipped")

    for path in sorted(d.glob(f"{prefix}chunk_[0-9][0-9][0-9][0-9][0-9].npz")):
        try:
            # our own handle: np.load(path) leaves its file open when the zip is unreadable
            with path.open("rb") as fh, np.load(fh, allow_pickle=False) as z:
                chunk = {k: z[k] for k in z.files}
        except Exception as exc:  # zipfile.BadZipFile, EOFError, ValueError, OSError, ...
            skip(path, f"unreadable, {type(exc).__name__}: {exc}")
            continue
        if parts and set(chunk) != set(parts):
            skip(path, f"fields {sorted(chunk)}, expected {sorted(parts)}")
            continue
        lengths = {len(v) for v in chunk.values()}
        if len(lengths) > 1:
            skip(path, f"fields of different lengths {sorted(lengths)}")
            continue
        poses = chunk.get("poses")
        if poses is not None and poses.dtype.kind == "f" and not np.all(np.isfinite(poses)):
            steps = int(np.count_nonzero(~np.isfinite(poses).reshape(len(poses), -1).all(axis=1)))
            skip(path, f"{steps} step(s) with NaN/inf poses")
            continue
        for k, v in chunk.items():
            parts.setdefault(k, []).append(v)
    if bad:
        warnings.warn(f"{d}: skipped {len(bad)} unreadable chunk(s): {'; '.join(bad)}",
                      RuntimeWarning, stacklevel=2)
    try:
        arrays = {k: np.concatenate(v) for k, v in parts.items()}
    except ValueError as exc:
        raise LogError(f"{d}: chunks of different shapes ({exc})") from exc
    return LoadedLog(meta, arrays, bad, problems)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as JSON atomically (temporary file, then rename); numpy values allowed."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(json.dumps(obj, indent=2, default=json_default, allow_nan=True) + "\n")
        os.replace(tmp, p)
    except OSError as exc:
        raise LogError(f"cannot write {p}: {exc}") from exc


def json_default(o: object) -> object:
    """``json.dumps(default=...)`` for numpy scalars and arrays and paths."""
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
