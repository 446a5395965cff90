"""Parameter sweeps of the Fig. 7 comparison: seeds x swarm sizes x presets x methods -> one CSV.

Each run is :func:`run_one`, a pure function of its :class:`RunSpec` (method, n, preset, seed and
the preset's comparison spec): the initial positions come from ``numpy.random.default_rng(seed)``
(so the four methods of one ``(n, preset, seed)`` share them, as in
:func:`robotarium_agg.studies.comparison.run_comparison`), and nothing else is random.  The same runs
therefore give the same rows whichever executor ran them; only ``wall_time`` differs.

Executors (:func:`run_sweep`):

``"serial"``
    In this process, in order.
``"process"`` (default)
    A local :class:`concurrent.futures.ProcessPoolExecutor` (``max_workers``).
``"dask"``
    A Dask distributed cluster: ``scheduler="tcp://host:8786"`` connects a
    ``dask.distributed.Client``, or pass a ready ``client=``.  Dask is the optional extra
    ``robotarium-agg[dask]`` and is imported only here.

Rows are appended to the CSV (and flushed) as each run finishes, in completion order; an
interrupted sweep (Ctrl-C stops the process pool at once) keeps every finished row.  Re-running
the same sweep onto the same CSV skips the runs whose ``config_hash`` (a hash of the run's full
config: method, n, preset, seed and the whole spec) is already present, whatever their status;
delete a row to re-run it.  A changed ``duration`` or ``dt`` therefore runs again.  :func:`load_results` reads the table back sorted by key.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..core.errors import (
    AggError,
    ConfigError,
    OptionError,
    ValueRangeError,
    WorkerLostError,
    check_options,
)
from ..core.optional import optional_import
from ..io.config import read_json_object
from .comparison import METHODS, ComparisonSpec, initial_poses, run_method, summarize_run

__all__ = [
    "COLUMNS",
    "DETERMINISTIC_COLUMNS",
    "EXECUTORS",
    "RunSpec",
    "SweepConfig",
    "execute",
    "expand",
    "load_results",
    "merge_results",
    "process_results",
    "run_one",
    "run_sweep",
]

T = TypeVar("T")

#: Columns of the results table, in order.
COLUMNS: tuple[str, ...] = (
    "method", "n", "preset", "seed", "final_mean_distance", "t_home_50", "t_home_90",
    "t_arrive_50", "t_arrive_90", "min_pair_distance", "collision_pair_steps",
    "distinct_colliding_pairs", "wall_time", "status", "config_hash")
#: Columns that must agree between executors (all but the wall time).
DETERMINISTIC_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c != "wall_time")
#: What a row is sorted by.
KEY: tuple[str, ...] = ("method", "n", "preset", "seed")
#: What resuming compares: a hash of the run's full config (:attr:`RunSpec.config_hash`).
RESUME_KEY = "config_hash"
EXECUTORS = ("serial", "process", "dask")



@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep (picklable; everything :func:`run_one` needs)."""

    method: str
    n: int
    preset: str
    seed: int
    spec: Mapping[str, Any]

    @property
    def key(self) -> tuple[str, str, str, str]:
        """``(method, n, preset, seed)`` as the CSV spells them."""
        return (self.method, str(self.n), self.preset, str(self.seed))

    @property
    def config_hash(self) -> str:
        """SHA-256 (16 hex digits) of everything the run depends on: method, n, preset, seed
        and the full comparison spec (``dt``, ``duration``, gains, ...), as canonical JSON.
        Resuming skips a run only when a row with this hash is present, so a changed
        ``duration`` or ``dt`` never reuses old rows."""
        blob = json.dumps({"method": self.method, "n": self.n, "preset": self.preset,
                           "seed": self.seed, "spec": self.spec}, sort_keys=True,
                          separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """A sweep: the product ``seeds x sizes x presets x methods``.

    Parameters
    ----------
    seeds : sequence of int
    sizes : sequence of int
        Swarm sizes N.
    methods : sequence of str
        Subset of :data:`robotarium_agg.studies.comparison.METHODS`.
    presets : mapping
        ``name -> dict`` of overrides of ``base`` (a :meth:`ComparisonSpec.from_dict` dict; nested
        dicts such as ``"gazi_passino"`` are merged key by key).
    base : mapping
        The common comparison spec (without ``n``).
    """

    seeds: tuple[int, ...]
    sizes: tuple[int, ...]
    methods: tuple[str, ...] = METHODS
    presets: Mapping[str, Mapping[str, Any]]
    base: Mapping[str, Any]

    KEYS = frozenset({"seeds", "sizes", "methods", "presets", "base", "comment"})

    def __post_init__(self) -> None:
        for name in ("seeds", "sizes", "methods"):
            vals = tuple(getattr(self, name))
            if not vals:
                raise ValueRangeError(f"{name}: expected a non-empty list, got {vals!r}")
            object.__setattr__(self, name, vals)
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueRangeError(f"seeds: expected integers >= 0, got {s!r}")
        for n in self.sizes:
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ValueRangeError(f"sizes: expected integers >= 1, got {n!r}")
        for m in self.methods:
            if m not in METHODS:
                raise OptionError(f"methods: expected some of {list(METHODS)}, got {m!r}")
        if not self.presets:
            raise ValueRangeError("presets: expected at least one preset (e.g. {\"paper\": {}}), "
                                  "got none")
        # validate every preset now, not in a worker an hour later
        for name in self.presets:
            ComparisonSpec.from_dict(self.preset_spec(name), n=self.sizes[0])

    def preset_spec(self, name: str) -> dict[str, Any]:
        """``base`` with preset ``name``'s overrides applied (nested dicts merged)."""
        if name not in self.presets:
            raise OptionError(f"preset: expected one of {sorted(self.presets)}, got {name!r}")
        spec = json.loads(json.dumps(dict(self.base)))  # deep copy of plain data
        for k, v in dict(self.presets[name]).items():
            if isinstance(v, Mapping) and isinstance(spec.get(k), Mapping):
                spec[k] = {**spec[k], **dict(v)}
            else:
                spec[k] = v
        return spec

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepConfig:
        """From a JSON object with keys ``seeds, sizes, methods, presets, base``."""
        check_options(dict(data), cls.KEYS, where="sweep config")
        kw = {k: v for k, v in data.items() if k != "comment"}
        for k in ("seeds", "sizes", "methods"):
            if k in kw:
                kw[k] = tuple(kw[k])
        if "presets" not in kw:
            kw["presets"] = {"default": {}}
        kw.setdefault("base", {})
        return cls(**kw)

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> SweepConfig:
        """From a JSON file; every problem is a :class:`ConfigError` naming the file."""
        data = read_json_object(path)
        for k in ("seeds", "sizes", "methods"):
            if k in data and not isinstance(data[k], list):
                raise ConfigError(f"{path}: key {k!r}: expected a list, got {data[k]!r}",
                                  file=str(path), key=k)
        for k in ("presets", "base"):
            if k in data and not isinstance(data[k], dict):
                raise ConfigError(f"{path}: key {k!r}: expected an object {{...}}, got "
                                  f"{data[k]!r}", file=str(path), key=k)
        try:
            return cls.from_dict(data)
        except (AggError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"{path}: {exc}", file=str(path)) from exc


def expand(config: SweepConfig) -> list[RunSpec]:
    """Every run of the sweep, ordered by (preset, n, seed, method)."""
    return [RunSpec(method=m, n=int(n), preset=p, seed=int(s), spec=config.preset_spec(p))
            for p, n, s, m in itertools.product(config.presets, config.sizes, config.seeds,
                                                config.methods)]


def _fmt(v: Any) -> str:
    """Exact, portable text of a cell (repr of floats round-trips)."""
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        f = float(v)
        return repr(f) if math.isfinite(f) else ("inf" if f > 0 else ("-inf" if f < 0 else "nan"))
    return str(v)


def run_one(run: RunSpec) -> dict[str, str]:
    """Run one sweep entry; returns its CSV row (strings).  Never raises for a failed run.

    The row's ``status`` is ``"ok"`` or ``"error: <type>: <message>"`` (then the metric cells are
    empty).  ``wall_time`` [s] is the only cell that depends on the machine.
    """
    t0 = time.perf_counter()
    row: dict[str, str] = {c: "" for c in COLUMNS}
    row.update(method=run.method, n=str(run.n), preset=run.preset, seed=str(run.seed),
               config_hash=run.config_hash)
    try:
        spec = ComparisonSpec.from_dict(run.spec, n=run.n)
        poses0 = initial_poses(spec, np.random.default_rng(run.seed))
        summary = summarize_run(run_method(run.method, spec, poses0), spec)
        for c in COLUMNS[4:-3]:
            row[c] = _fmt(summary[c])
        row["status"] = "ok"
    except Exception as exc:
        msg = " ".join(str(exc).split())
        row["status"] = f"error: {type(exc).__name__}: {msg}"
    row["wall_time"] = _fmt(time.perf_counter() - t0)
    return row


def load_results(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The CSV's rows sorted by key ``(method, n, preset, seed)`` (an absent file: no rows)."""
    p = Path(path)
    if not p.exists():
        return []
    with p.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return sorted(rows, key=lambda r: (r["method"], int(r["n"]), r["preset"], int(r["seed"])))


def _existing_keys(path: Path, columns: Sequence[str] = COLUMNS,
                   key: Sequence[str] = KEY) -> set[tuple[str, ...]]:
    """Keys of the rows already in the CSV at ``path`` (shared with the other studies); the
    sweep itself resumes by ``(config_hash,)``."""
    if not path.exists():
        return set()
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is not None and tuple(reader.fieldnames) != tuple(columns):
            raise ValueRangeError(f"csv: expected the columns {list(columns)} in {path}, got "
                                  f"{reader.fieldnames} (a table of an older version: write to "
                                  f"a new file)")
        return {tuple(r[k] for k in key) for r in reader}


class _Appender:
    """Appends rows to the CSV, header first if the file is new or empty; flushes each row."""

    def __init__(self, path: Path, columns: Sequence[str] = COLUMNS) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        new = not path.exists() or path.stat().st_size == 0
        self.fh = path.open("a", newline="")
        self.writer = csv.DictWriter(self.fh, fieldnames=list(columns))
        if new:
            self.writer.writeheader()
            self.fh.flush()

    def write(self, row: Mapping[str, str]) -> None:
        self.writer.writerow(row)
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def _rows(path: Path) -> list[dict[str, str]]:
    """The CSV's rows in file order (an absent file: no rows)."""
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def merge_results(dest: str | os.PathLike[str], sources: Sequence[str | os.PathLike[str]], *,
                  columns: Sequence[str] = COLUMNS, key: Sequence[str] = KEY,
                  ignore: Sequence[str] = ("wall_time",)) -> tuple[int, int]:
    """Append to the CSV ``dest`` the rows of ``sources`` whose key it lacks, in source order.

    How runs split over several output folders (streams onto copies of one CSV) come back
    together.  A key already present (in ``dest`` or an earlier source) is skipped if its
    row agrees in every column but ``ignore``; a row that disagrees is a
    :class:`ValueRangeError` raised before anything is written.  ``dest`` only grows (the
    sweep's own appender), so its existing rows keep their bytes.  Returns
    ``(rows appended, duplicate keys skipped)``."""
    dest_p = Path(dest)
    seen: dict[tuple[str, ...], dict[str, str]] = {}
    _existing_keys(dest_p, columns, key)   # checks dest's columns
    for r in _rows(dest_p):
        seen[tuple(r[k] for k in key)] = r
    new: list[dict[str, str]] = []
    dup = 0
    for src in sources:
        src_p = Path(src)
        if not src_p.exists():
            raise ValueRangeError(f"sources: expected existing CSV files, got {str(src_p)!r}")
        _existing_keys(src_p, columns, key)   # checks the source's columns
        for r in _rows(src_p):
            k = tuple(r[c] for c in key)
            old = seen.get(k)
            if old is None:
                seen[k] = r
                new.append(r)
                continue
            diff = [c for c in columns if c not in ignore and old[c] != r[c]]
            if diff:
                raise ValueRangeError(f"sources: key {dict(zip(key, k))} has two different rows "
                                      f"(columns {diff}) in {str(src_p)!r}: nothing written")
            dup += 1
    out = _Appender(dest_p, columns)
    try:
        for r in new:
            out.write(r)
    finally:
        out.close()
    return len(new), dup


def _serial(runs: Sequence[Any], fn: Callable[[Any], dict[str, str]] = run_one
            ) -> Iterator[dict[str, str]]:
    for r in runs:
        yield fn(r)


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it stops the workers), and SIGTERM
    ends a worker quietly (the default action), not through the CLI's KeyboardInterrupt handler
    that a forked worker inherits (``pkill -f`` signals the workers too)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class _DeferredInterrupts:
    """While active (main thread only), SIGINT and a Python-handled SIGTERM set a flag instead of
    raising ``KeyboardInterrupt`` wherever the main thread happens to be; :meth:`check` raises it
    at a safe point. An interrupt raised inside concurrent.futures' own lock handling can leave a
    future's lock held, and the pool's manager thread then blocks on it, so that the process
    hangs at exit instead of stopping. Signals that are ignored or have the default action stay
    as they are."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _DeferredInterrupts:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old = signal.getsignal(sig)
                if callable(old):
                    self._old[sig] = old
                    signal.signal(sig, self._note)
        return self

    def _note(self, signum: int, frame: Any) -> None:
        self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt(f"signal {self.signum}")

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def process_results(fn: Callable[[Any], T], items: Iterable[Any],
                    max_workers: int | None, poll: float = 0.2) -> Iterator[T]:
    """``fn(item)`` for every item on a local process pool, yielded as each finishes. When the
    consumer stops early (an interrupt, an error) the queued items are cancelled and the running
    workers terminated at once, rather than waited for: what finished is already yielded, and
    the in-flight work is redone on resume. An interrupt is taken within ``poll`` seconds [s],
    at a point outside the pool's locks (:class:`_DeferredInterrupts`).  A worker that dies
    without a result (a signal sent to it alone, the out-of-memory killer) raises
    :class:`~robotarium_agg.core.errors.WorkerLostError`."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool
    ex = ProcessPoolExecutor(max_workers=max_workers, initializer=_ignore_sigint)
    futs = [ex.submit(fn, item) for item in items]
    finished = False
    with _DeferredInterrupts() as interrupts:
        try:
            order = {f: i for i, f in enumerate(futs)}
            pending = set(futs)
            while pending:
                done, pending = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=order.__getitem__):  # ties in submission order
                    interrupts.check()
                    try:
                        res = f.result()
                    except BrokenProcessPool as exc:
                        raise WorkerLostError(
                            "a worker process ended without a result (killed by a signal, or "
                            "out of memory); the rows finished before it are kept: run the same "
                            "command again to resume") from exc
                    yield res
                interrupts.check()
            finished = True
        finally:
            if finished:
                ex.shutdown(wait=True)
            else:
                for f in futs:
                    f.cancel()
                procs = list(getattr(ex, "_processes", {}).values())
                for p in procs:
                    p.terminate()
                ex.shutdown(wait=False, cancel_futures=True)
                for p in procs:
                    p.join(timeout=2.0)


def _process(runs: Sequence[Any], max_workers: int | None,
             fn: Callable[[Any], dict[str, str]] = run_one) -> Iterator[dict[str, str]]:
    return process_results(fn, runs, max_workers)


def _import_dask() -> Any:
    return optional_import("dask.distributed", extra="dask", needed_by="executor='dask'")


def _dask(runs: Sequence[Any], scheduler: str | None, client: Any,
          fn: Callable[[Any], dict[str, str]] = run_one) -> Iterator[dict[str, str]]:
    dd = _import_dask()
    own = client is None
    if own:
        if not scheduler:
            raise OptionError("scheduler: expected a Dask scheduler address such as "
                              "'tcp://host:8786' (or pass client=), got none")
        client = dd.Client(scheduler)
    try:
        futs = [client.submit(fn, r, pure=False) for r in runs]
        try:
            for f in dd.as_completed(futs):
                yield f.result()
        finally:
            for f in futs:
                f.cancel()
    finally:
        if own:
            client.close()


def run_sweep(config: SweepConfig, csv_path: str | os.PathLike[str], *,
              executor: str = "process", max_workers: int | None = None,
              scheduler: str | None = None, client: Any = None,
              on_row: Callable[[dict[str, str]], None] | None = None,
              limit: int | None = None) -> list[dict[str, str]]:
    """Run every run of ``config`` not yet in ``csv_path``, appending each row as it finishes.

    Parameters
    ----------
    config : SweepConfig
    csv_path : path
        The results table (created with a header if absent).
    executor : {"serial", "process", "dask"}
    max_workers : int or None
        Processes of the local pool (``None``: ``os.cpu_count()``).
    scheduler : str or None
        Dask scheduler address (``executor="dask"`` without ``client``).
    client : dask.distributed.Client, optional
        A client to use (not closed here), e.g. on a ``LocalCluster``.
    on_row : callable, optional
        Called with each new row after it is written.
    limit : int or None
        Run at most this many of the missing runs (then stop; the rest stay for a re-run).

    Returns
    -------
    list of dict
        The rows written by this call, in completion order.
    """
    if not isinstance(config, SweepConfig):
        raise OptionError(f"config: expected a SweepConfig, got {type(config).__name__}")
    if executor not in EXECUTORS:
        raise OptionError(f"executor: expected one of {list(EXECUTORS)}, got {executor!r}")
    if executor != "dask" and (scheduler is not None or client is not None):
        raise OptionError(f"scheduler/client: only for executor='dask', got executor={executor!r}")
    if max_workers is not None:
        if isinstance(max_workers, bool) or not isinstance(max_workers, int) or max_workers < 1:
            raise ValueRangeError(f"max_workers: expected an int >= 1, got {max_workers!r}")
    path = Path(csv_path)
    done = _existing_keys(path, key=(RESUME_KEY,))
    todo = [r for r in expand(config) if (r.config_hash,) not in done]
    if limit is not None:
        todo = todo[:max(0, int(limit))]
    return execute(todo, path, fn=run_one, columns=COLUMNS, executor=executor,
                   max_workers=max_workers, scheduler=scheduler, client=client, on_row=on_row)


def execute(todo: Sequence[Any], path: Path, *, fn: Callable[[Any], dict[str, str]],
            columns: Sequence[str], executor: str = "process", max_workers: int | None = None,
            scheduler: str | None = None, client: Any = None,
            on_row: Callable[[dict[str, str]], None] | None = None) -> list[dict[str, str]]:
    """Run ``fn`` on each of ``todo`` with an executor, appending each row to the CSV ``path``.

    Shared by the studies (sweeps, robustness): rows are written and flushed in completion
    order, so an interrupted study keeps every finished row.  ``fn`` must be picklable for the
    process and Dask executors.  Returns the rows written, in completion order.
    """
    if not todo:
        return []
    rows: Iterable[dict[str, str]]
    if executor == "serial":
        rows = _serial(todo, fn)
    elif executor == "process":
        rows = _process(todo, max_workers, fn)
    else:
        rows = _dask(todo, scheduler, client, fn)
    out: list[dict[str, str]] = []
    app = _Appender(path, columns)
    try:
        for row in rows:
            app.write(row)
            out.append(row)
            if on_row is not None:
                on_row(row)
    finally:
        app.close()
        close = getattr(rows, "close", None)
        if callable(close):
            close()
    return out
