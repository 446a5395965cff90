"""``robotarium-agg``: the command line.

Every subcommand is one line of :data:`COMMANDS`; its parser and handler live in the module
that owns the feature, as a pair ``add_parser(subparsers) -> ArgumentParser`` and
``main(args) -> int``. Only the module of the subcommand being run is imported.
Shared options (``--out``, ``--seed``, ``--n``, ``--duration``, ``--method``, ``--gains``,
``--overwrite``, ``--show``) come from :func:`robotarium_agg.io.cliopts.add_options`;
``--quiet`` and ``--debug`` are on every subcommand.

Conventions, implemented here once:

* a user error (any :class:`~robotarium_agg.core.errors.AggError`, an argparse usage error, a
  missing or unwritable file) prints ONE line naming the argument, what was expected and what
  was given; no traceback unless ``--debug``;
* exit codes: 0 clean run; 1 refused or unclean run (collisions, boundary exits, preflight
  refusal: the handler returns 1, or raises a :data:`REFUSED` error); 2 usage error; 130
  interrupt (Ctrl-C, or SIGTERM, which is handled the same way so partial results are kept).
"""

from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from . import __version__
from .core.errors import AggError, DriveInTimeoutError, PreflightError, WorkerLostError
from .io.cliopts import add_options

#: (command words, owning module, one-line help). The module defines ``add_parser(subparsers)``
#: (adding the parser named by the last word and returning it) and ``main(args) -> int``.
#: A two-word command (``study compactness``) goes under the group named by its first word.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("info", "robotarium_agg.robotarium.cli_info", "which rps was found, and the version"),
    ("gains", "robotarium_agg.robotarium.cli_gains", "check a gain preset against the paper"),
    ("run", "robotarium_agg.robotarium.cli_run", "run a scenario in the installed simulator"),
    ("submit", "robotarium_agg.testbed.submit", "write, preflight and describe a submission"),
    ("preflight", "robotarium_agg.testbed.preflight", "check a submission in the testbed's "
     "software"),
    ("returned", "robotarium_agg.testbed.returned", "metrics, plots, animation of returned data"),
    ("agreement", "robotarium_agg.testbed.agreement", "rps v2's counters vs ours, random runs"),
    ("study compactness", "robotarium_agg.studies.compactness",
     "compactness of seven aggregation methods over N and seeds"),
    ("study robustness", "robotarium_agg.studies.cli_robustness",
     "fault and noise breaking points"),
)

#: Groups of two-word commands: group word -> help.
GROUPS: dict[str, str] = {"study": "studies beyond the paper's figures"}

#: Errors that mean "refused / unclean / not finished", exit code 1 (every other AggError is a
#: usage error, 2).
REFUSED: tuple[type[BaseException], ...] = (PreflightError, DriveInTimeoutError, WorkerLostError)

EXIT_OK, EXIT_UNCLEAN, EXIT_USAGE, EXIT_INTERRUPT = 0, 1, 2, 130

PROG = "robotarium-agg"


class UsageError(Exception):
    """An argparse usage error, raised instead of argparse's print-usage-and-exit."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(self.prog, message)


def _common() -> _Parser:
    p = _Parser(add_help=False)
    add_options(p, "quiet", "debug")
    return p


def _words(argv: Sequence[str]) -> list[str]:
    """The leading non-option tokens of ``argv`` (the command words)."""
    out = []
    for a in argv:
        if a.startswith("-"):
            continue
        out.append(a)
        if len(out) == 2:
            break
    return out


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the subcommand it names is imported (others are stubs)."""
    common = _common()
    p = _Parser(prog=PROG, description="Swarm aggregation without communication "
                                       "(Shah & Vachhani, RA-L 2019) on the Robotarium.",
                formatter_class=argparse.RawDescriptionHelpFormatter, parents=[common])
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser,
                           metavar="COMMAND")
    groups: dict[str, Any] = {}
    words = None if argv is None else _words(argv)
    for cmd, module, helptext in COMMANDS:
        parts = cmd.split()
        target = sub
        if len(parts) == 2:
            if parts[0] not in groups:
                g = sub.add_parser(parts[0], help=GROUPS.get(parts[0], ""), parents=[common])
                groups[parts[0]] = g.add_subparsers(dest="subcommand", required=True,
                                                    parser_class=_Parser, metavar="STUDY")
            target = groups[parts[0]]
        if words is None or words[:len(parts)] == parts:
            mod = importlib.import_module(module)
            cp = mod.add_parser(target)
            cp.set_defaults(func=mod.main)
            add_options(cp, "quiet", "debug")  # on every subcommand, after its word too
        else:
            target.add_parser(parts[-1], help=helptext, add_help=False)
    return p


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    lines = [re.sub(r"^\s*-\s+", "", ln).strip() for ln in text.splitlines() if ln.strip()]
    return "; ".join(ln.rstrip(":") if i < len(lines) - 1 else ln for i, ln in enumerate(lines))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``robotarium-agg``; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    return _run(build_parser, argv)


def _terminated(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _run(make_parser: Any, argv: list[str], base: str = PROG) -> int:
    debug = "--debug" in argv
    prog = base
    # SIGTERM (a killed job) is handled like Ctrl-C: partial results are kept, exit 130
    old = signal.signal(signal.SIGTERM, _terminated)
    try:
        parser = make_parser(argv)
        args = parser.parse_args(argv)
        prog = " ".join([base, *[w for w in (getattr(args, "command", None),
                                             getattr(args, "subcommand", None)) if w]])
        return int(args.func(args) or 0)
    except UsageError as exc:
        if debug:
            traceback.print_exc()
        print(f"{exc.prog}: error: {_one_line(exc)} (see {exc.prog} --help)", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPT
    except (AggError, OSError) as exc:
        if debug:
            traceback.print_exc()
        kind = type(exc).__name__
        print(f"{prog}: {kind}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_UNCLEAN if isinstance(exc, REFUSED) else EXIT_USAGE
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_USAGE
    finally:
        signal.signal(signal.SIGTERM, old)


def standalone(add_parser: Any, handler: Any, argv: Sequence[str] | None = None) -> int:
    """``python -m <module>`` for a subcommand module: the same parser, errors and exit codes.

    Use as ``if __name__ == "__main__": sys.exit(standalone(add_parser, main))``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)

    def make(_argv: object) -> argparse.ArgumentParser:
        p = _Parser(prog=PROG)
        sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
        cp = add_parser(sub)
        cp.set_defaults(func=handler)
        add_options(cp, "quiet", "debug")
        return p

    name = add_parser(argparse.ArgumentParser().add_subparsers()).prog.split()[-1]
    return _run(make, [name, *argv])


def script(prog: str, add_arguments: Any, handler: Any, argv: Sequence[str] | None = None, *,
           description: str | None = None) -> int:
    """A standalone script (``experiments/``) with this module's errors and exit codes.

    ``add_arguments(parser)`` adds the script's options (use
    :func:`robotarium_agg.io.cliopts.add_options` for the shared ones); ``handler(args) -> int``
    runs it. ``--quiet`` and ``--debug`` are added here. A user error prints one line
    (``prog: ConfigError: ...``), exit 2; an interrupt exits 130.
    """
    argv = list(sys.argv[1:] if argv is None else argv)

    def make(_argv: object) -> argparse.ArgumentParser:
        p = _Parser(prog=prog, description=description)
        add_arguments(p)
        add_options(p, "quiet", "debug")
        p.set_defaults(func=handler)
        return p

    return _run(make, argv, base=prog)


if __name__ == "__main__":
    sys.exit(main())
