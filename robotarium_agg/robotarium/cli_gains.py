"""``robotarium-agg gains``: a gain preset against the paper's conditions (3), (7), (8), (9)
and the two Robotarium platforms' wheel limits."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..io.cliopts import add_options


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser("gains", help="check a gain preset against the paper's inequalities",
                              description=__doc__)
    add_options(p, "gains", default="ROBOTARIUM_GTERNAL")
    # the old spelling, kept as an alias
    p.add_argument("--preset", dest="preset", choices=p._option_string_actions["--gains"].choices,
                   help=argparse.SUPPRESS)
    return p


def main(args: argparse.Namespace) -> int:
    from ..core.gains import check, preset
    from .platform import GRITSBOT_V1, GTERNAL, check_platform
    name = args.preset or args.gains
    g = preset(name)
    print(f"{name}: {json.dumps(g.as_dict())}")
    print(check(g))
    from ..core.latency import latency_steps_paper
    from .platform import TIME_STEP
    def steps(k: int) -> str:
        return f"up to k = {k}" if k >= 0 else "not even at k = 0"

    for dt, where in ((TIME_STEP, "the Robotarium's step"), (0.05, "the open-plane study's")):
        print(f"latency of k steps at dt = {dt} s ({where}): (9) holds "
              f"{steps(latency_steps_paper(g, dt))} sampled, "
              f"{steps(latency_steps_paper(g, dt, sampled=False))} in continuous time "
              "(core/latency.py)")
    for p in (GTERNAL, GRITSBOT_V1):
        print(f"-- {p.name}")
        print(check_platform(g, p))
    return 0
