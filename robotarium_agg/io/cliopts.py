"""The options every ``robotarium-agg`` subcommand shares, defined once.

A subcommand module (see :mod:`robotarium_agg.cli` and ``docs/cli.md``) calls::

    def add_parser(subparsers):
        p = subparsers.add_parser("run", help="...")
        add_options(p, "out", "seed", "n", "duration", "overwrite", "show")
        add_options(p, "method", choices=("paper", "barrier"))
        return p

and gets the same names, types, defaults and one-line error messages everywhere. ``--quiet``
and ``--debug`` are added to every subcommand by :mod:`robotarium_agg.cli` itself.

The type functions raise :class:`argparse.ArgumentTypeError`, which argparse turns into
``argument --seed: expected an integer >= 0, got '-1'`` -- naming the argument, what was
expected and what was given. Only the standard library and the preset registry
(:data:`robotarium_agg.core.gains.PRESETS`) are imported here.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..core.gains import PRESETS

__all__ = [
    "OPTIONS",
    "add_options",
    "nonneg_int",
    "out_dir",
    "positive_float",
    "positive_int",
    "progress",
]

def _int_at_least(text: str, minimum: int) -> int:
    """``text`` as a base-10 integer >= ``minimum``; ``10.7`` is refused, not truncated."""
    try:
        v = int(text, 10)
    except ValueError:
        v = minimum - 1
    if v < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
    return v


def nonneg_int(text: str) -> int:
    """An integer >= 0 (``--seed``)."""
    return _int_at_least(text, 0)


def positive_int(text: str) -> int:
    """An integer >= 1 (``--n``); ``10.7`` is refused, not truncated."""
    return _int_at_least(text, 1)


def positive_float(text: str) -> float:
    """A finite number > 0 (``--duration`` [s])."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def out_dir(text: str) -> Path:
    """A folder path that is not empty and not an existing file (``--out``).

    Whether a *used* folder may be written into is the subcommand's call (``--overwrite``).
    """
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder path, got '' (an empty path)")
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"expected a folder, got {text!r} (an existing file)")
    return p


#: name -> (flags, add_argument keywords). ``method`` needs ``choices=`` from the caller.
OPTIONS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "out": (("--out",), dict(type=out_dir, metavar="DIR", help="output folder")),
    "seed": (("--seed",), dict(type=nonneg_int, default=0, help="random seed, integer >= 0 "
                                                                 "(default 0)")),
    "n": (("--n",), dict(type=positive_int, default=None, metavar="N",
                         help="number of robots / agents (default: the scenario's)")),
    "duration": (("--duration",), dict(type=positive_float, default=None, metavar="S",
                                       help="controller time [s] (default: the scenario's)")),
    "method": (("--method",), dict(default=None, help="controller")),
    "gains": (("--gains",), dict(choices=tuple(PRESETS), default=None, metavar="PRESET",
                                 help=f"gain preset, one of {', '.join(PRESETS)}")),
    "overwrite": (("--overwrite",), dict(action="store_true",
                                         help="replace the contents of a used --out folder")),
    "show": (("--show",), dict(action="store_true", help="open a live figure")),
    "quiet": (("--quiet", "-q"), dict(action="store_true", default=argparse.SUPPRESS,
                                      help="no progress bar, only the verdict line")),
    "debug": (("--debug",), dict(action="store_true", default=argparse.SUPPRESS,
                                 help="show the traceback of an error")),
}


def add_options(parser: argparse.ArgumentParser, *names: str, required: tuple[str, ...] = (),
                **overrides: Any) -> None:
    """Add the shared options ``names`` to ``parser``.

    ``required`` lists names that must be given; ``overrides`` replace add_argument keywords of
    every added option (typically ``choices=`` and ``default=`` for ``method``).
    """
    for name in names:
        if name not in OPTIONS:
            raise KeyError(f"option: expected one of {sorted(OPTIONS)}, got {name!r}")
        flags, kw = OPTIONS[name]
        kw = dict(kw, **overrides)
        if name == "method" and "choices" in kw and kw.get("default") is None:
            kw["default"] = kw["choices"][0]
        if name in required:
            kw.pop("default", None)
            kw["required"] = True
        parser.add_argument(*flags, dest=name, **kw)


def progress(args: argparse.Namespace, total: float, *, label: str = "") -> Any:
    """The shared progress bar (:class:`robotarium_agg.io.progress.Progress`) for a subcommand.

    Drawn on stderr when it is a terminal and ``--quiet`` was not given; silent otherwise.
    """
    from .progress import Progress
    enabled = False if getattr(args, "quiet", False) else None
    return Progress(total, stream=sys.stderr, enabled=enabled, label=label)
