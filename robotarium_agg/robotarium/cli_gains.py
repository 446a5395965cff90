"""``robotarium-agg gains``: a gain preset against the paper's conditions (3), (7), (8), (9)
and the two Robotarium platforms' wheel limits."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..io.cliopts import add_options, nonneg_int


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser("gains", help="check a gain preset against the paper's inequalities",
                              description=__doc__)
    add_options(p, "gains", default="ROBOTARIUM_GTERNAL")
    p.add_argument("--latency", type=nonneg_int, default=None, metavar="K",
                   help="also print the lam that (9) needs under K steps of latency")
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
    if args.latency is not None:
        from ..core.errors import GainError
        from ..core.latency import lam_for_latency
        k = args.latency
        for dt, where in ((TIME_STEP, "the Robotarium's step"), (0.05, "the open-plane study's")):
            need = []
            for sampled in (True, False):
                try:
                    need.append(f"lam > {lam_for_latency(g, dt, k, sampled=sampled):.4g} m/s^2")
                except GainError:
                    need.append("no lam (the delay alone closes d_c - d_phi)")
            print(f"(9) under k = {k} steps at dt = {dt} s ({where}): {need[0]} sampled, "
                  f"{need[1]} in continuous time; {name} has lam = {g.lam:g} m/s^2")
    for p in (GTERNAL, GRITSBOT_V1):
        print(f"-- {p.name}")
        print(check_platform(g, p))
    return 0
