"""Run one Robotarium scenario in the installed rps simulator: ``robotarium-agg run``.

    python experiments/robotarium/run.py ring --out runs/ring [--seed 0] [--n N] [--show]
        [--skip-init] [--safety-net] [--duration S] [--method {paper,barrier,ours}]

The same command, options, messages and exit codes as ``robotarium-agg run`` (see
``robotarium-agg run --help``), for a checkout without the console script on the PATH.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    from robotarium_agg.cli import main as cli_main

    return cli_main(["run", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
