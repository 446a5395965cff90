"""Tune the tight law's near range d_b on the ring scenario (20 robots), without rps.

    python experiments/robotarium/tune_tight.py --near-range 0.23 --seeds 101,102,103,104
    python experiments/robotarium/tune_tight.py --near-range 0.23 --ring-hold --seeds 101,102

The package's Robotarium adapter drives :class:`~robotarium_agg.core.tight_law.TightController`
on an Euler unicycle world with the testbed's step (0.033 s), from the scenario's initial poses
(no drive-in), on the testbed gains (ROBOTARIUM_GTERNAL, R_th = 0.6 m). One line per seed:
robots inside R_th at the end and the closest centre distance over the run [m]. The seeds
101-104 are the tuning seeds; the reported Robotarium runs (docs/compactness.md) use others.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np


class EulerUnicycles:
    """rps v2's unicycle Euler step without its drive-in (the backend the adapter expects)."""

    time_step = 0.033

    def __init__(self, poses: np.ndarray) -> None:
        self.poses = np.array(poses, dtype=float)
        self.v = np.zeros((2, self.poses.shape[1]))

    def get_poses(self) -> np.ndarray:
        return self.poses.copy()

    def set_velocities(self, ids: object, v: np.ndarray | None = None) -> None:
        self.v = np.array(v if v is not None else ids, dtype=float)

    def step(self) -> None:
        p, (v, w) = self.poses, self.v
        dt = self.time_step
        p[0] += dt * v * np.cos(p[2])
        p[1] += dt * v * np.sin(p[2])
        p[2] = np.arctan2(np.sin(p[2] + dt * w), np.cos(p[2] + dt * w))


def run(seed: int, near_range: float, creep_speed: float, duration: float,
        ring_hold: bool = False) -> tuple[int, float]:
    """(robots inside R_th at the end, closest centre distance over the run [m])."""
    from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL
    from robotarium_agg.core.tight_law import TightController, TightParams
    from robotarium_agg.robotarium.adapter import AggregationAdapter
    from robotarium_agg.robotarium.scenarios import make_scenario

    sc = make_scenario("ring", seed=seed, gains=ROBOTARIUM_GTERNAL)
    world = EulerUnicycles(sc.initial_poses)
    ctrl = TightController(sc.gains, sc.n, TightParams(near_range=near_range,
                                                       creep_speed=creep_speed,
                                                       ring_hold=ring_hold),
                           dt=world.time_step)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring, controller=ctrl)
    closest = np.inf
    for _ in range(round(duration / world.time_step)):
        ad.step()
        x = world.poses
        d = np.hypot(x[0][:, None] - x[0][None], x[1][:, None] - x[1][None])
        np.fill_diagonal(d, np.inf)
        closest = min(closest, float(d.min()))
    r = np.hypot(world.poses[0] - sc.target[0], world.poses[1] - sc.target[1])
    return int((r <= sc.gains.R_th).sum()), closest


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--near-range", type=float, required=True, help="d_b [m]")
    ap.add_argument("--creep-speed", type=float, default=0.1, help="v_c [m/s]")
    ap.add_argument("--duration", type=float, default=180.0, help="controller time [s]")
    ap.add_argument("--ring-hold", action="store_true",
                    help="blocked robots inside R_th hold their heading (TightParams.ring_hold)")
    ap.add_argument("--seeds", default="101,102,103,104")
    a = ap.parse_args(argv)
    inside = []
    for s in (int(x) for x in a.seeds.split(",")):
        n_in, closest = run(s, a.near_range, a.creep_speed, a.duration, a.ring_hold)
        inside.append(n_in)
        print(f"d_b={a.near_range} v_c={a.creep_speed} ring_hold={a.ring_hold} seed={s} inside={n_in} "
              f"closest={closest:.4f}", flush=True)
    print(f"mean inside {np.mean(inside):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
