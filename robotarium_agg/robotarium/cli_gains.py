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
    for dt, where in ((TIME_STEP, "the Robotarium's step"), (0.05, "the open-plane study's")):
        k = latency_steps_paper(g, dt)
        print(f"latency: (9) with k steps of delay holds up to k = {k} at dt = {dt} s ({where})"
              if k >= 0 else f"latency: (9) fails without delay at dt = {dt} s ({where})")
    for p in (GTERNAL, GRITSBOT_V1):
        print(f"-- {p.name}")
        print(check_platform(g, p))
    return 0
