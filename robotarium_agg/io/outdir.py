"""Output folders that never mix two runs.

:func:`fresh_output` hands out a staging folder beside the requested one
(``.<name>.partial-<pid>``); the run writes everything there, and when it ends -- finished,
interrupted or crashed -- the staging folder is renamed to the requested name. A used folder
(one with files in it) is refused unless ``overwrite`` is given, and then it is replaced as a
whole only at that final rename, so an old ``metrics.json`` can never sit beside a new partial
log. ``overwrite`` refuses, too, a folder holding files a run does not write (so that
``--out ~`` cannot delete a home folder).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..core.errors import ValueRangeError

__all__ = ["RUN_OUTPUTS", "check_out", "fresh_output"]

#: What a run writes into its folder (``*.png`` too): the only entries ``overwrite`` replaces.
RUN_OUTPUTS = frozenset({"log", "metrics.json", "verifier_report.json", "preflight_report.json"})


def _is_run_output(p: Path) -> bool:
    return p.name in RUN_OUTPUTS or p.suffix in (".png", ".gif", ".mp4", ".csv")


def check_out(out: str | os.PathLike[str], *, overwrite: bool, option: str = "--out") -> Path:
    """``out`` as a Path, refused (:class:`ValueRangeError`) if it cannot take a new run."""
    p = Path(out)
    if str(out).strip() == "":
        raise ValueRangeError(f"{option}: expected a folder path, got '' (an empty path)")
    if p.exists() and not p.is_dir():
        raise ValueRangeError(f"{option}: expected a folder, got {str(p)!r} (an existing file)")
    if p.is_dir():
        entries = sorted(p.iterdir())
        if entries and not overwrite:
            raise ValueRangeError(f"{option}: expected a new or empty folder, got {str(p)!r} "
                                  f"(it holds {len(entries)} entries; pass --overwrite to "
                                  f"replace them)")
        foreign = [e.name for e in entries if not _is_run_output(e)]
        if foreign and overwrite:
            raise ValueRangeError(f"{option}: --overwrite replaces only a run's files, got "
                                  f"{str(p)!r} holding others ({', '.join(foreign[:3])}"
                                  f"{', ...' if len(foreign) > 3 else ''}); choose another folder")
    return p


@contextmanager
def fresh_output(out: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a fresh staging folder; on exit (also on an exception) it becomes ``out``.

    A staging folder left empty (the run failed before writing anything) is removed instead,
    and ``out`` is left as it was.
    """
    dest = check_out(out, overwrite=overwrite)
    dest.parent.mkdir(parents=True, exist_ok=True)
    stage = dest.parent / f".{dest.name}.partial-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    try:
        yield stage
    finally:
        if not any(stage.iterdir()):  # nothing written (e.g. refused before it ran): no folder
            stage.rmdir()
        else:
            _replace(stage, dest)


def _replace(stage: Path, dest: Path) -> None:
    old = None
    if dest.exists():
        old = dest.parent / f".{dest.name}.old-{os.getpid()}"
        os.replace(dest, old)
    os.replace(stage, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
