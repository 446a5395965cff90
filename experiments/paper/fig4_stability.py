"""Fig. 4 of Shah & Vachhani (RA-L 2019): stability of the aggregate under a perturbation.

800 agents spawned about 80 m from O on the upper half-plane aggregate with the Table I
simulation gains and R_th = 5 m; at t = 150 s about 20 % of them (chosen at random) are removed
and re-spawned far from O (the same annulus, at least d_c from everyone), and the run goes on to
t = 225 s.  The paper reports 85 % "engaged" at t = 140 s and 84 % at t = 225 s, counting both of
Theorem 1's categories.  We report three fractions (see ``robotarium_agg.viz.plots``):

* ``converged``: HOME (stopped inside R_th) or ENGAGED with v = 0;
* ``engaged_or_home``: controller mode ENGAGED or HOME;
* ``engaged``: controller mode ENGAGED only.

Run::

    python experiments/paper/fig4_stability.py --config experiments/paper/fig4_stability.json \\
        --seed 1 --out out/fig4
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common
from _common import Event, Setup, cli, experiment_runner, fraction_at, make_gains, save

from robotarium_agg.core.errors import ValueRangeError
from robotarium_agg.core.metrics import mean_distance
from robotarium_agg.io.runlog import LoadedLog
from robotarium_agg.sim.world import SwarmSim, spawn_annulus

NAME = "fig4_stability"
HERE = Path(__file__).resolve().parent
DEFAULTS: dict[str, Any] = {
    "n_agents": 800, "gains": "TABLE_I_SIMULATION", "gain_overrides": {"R_th": 5.0},
    "spawn_r_min": 60.0, "spawn_r_max": 100.0, "spawn_sector_deg": [0.0, 180.0],
    "min_spacing": 2.5, "dt": 0.05, "duration": 225.0, "perturb_time": 150.0,
    "perturb_fraction": 0.2, "respawn_r_min": 60.0, "respawn_r_max": 100.0, "record_every": 5,
    "snapshot_times": [20.0, 60.0, 140.0, 152.0, 225.0], "report_times": [140.0, 225.0],
    "speed_recovery": "eq20",
}


def respawn_far(sim: SwarmSim, rng: np.random.Generator, fraction: float, r_min: float,
                r_max: float, sector: tuple[float, float], spacing: float) -> dict[str, Any]:
    """Remove ``round(fraction N)`` random agents and put them back in the annulus, every new
    position at least ``spacing`` [m] from each other and from every agent that stays."""
    k = round(fraction * sim.n)
    idx = np.sort(rng.choice(sim.n, size=k, replace=False))
    stay = np.setdiff1d(np.arange(sim.n), idx)
    kept = sim.poses[:2, stay]
    for _ in range(20):
        cand = spawn_annulus(2 * k, r_min, r_max, rng, min_spacing=spacing, sector=sector)
        ok = _nearest_distance(cand[:2], kept) >= spacing
        if ok.sum() >= k:
            new = cand[:, np.flatnonzero(ok)[:k]]
            sim.respawn(idx, new)
            return {"agents": idx.tolist(), "count": k}
    raise ValueRangeError(f"respawn: could not place {k} agents {spacing} m apart in "
                          f"[{r_min}, {r_max}] m away from the swarm; widen the annulus")


def _nearest_distance(points: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Distance [m] from each of ``points`` (2, K) to the closest of ``others`` (2, M), as
    ``sqrt(dx*dx + dy*dy)`` (a k-d tree query's numbers; brute force in blocks of points,
    cheaper here than importing ``scipy.spatial``)."""
    out = np.full(points.shape[1], np.inf)
    if others.shape[1] == 0:
        return out
    step = max(1, (1 << 20) // others.shape[1])
    for a in range(0, points.shape[1], step):
        dx = points[0, a:a + step, None] - others[0, None, :]
        dy = points[1, a:a + step, None] - others[1, None, :]
        out[a:a + step] = np.sqrt((dx * dx + dy * dy).min(axis=1))
    return out


def setup(cfg: Mapping[str, Any], rng: np.random.Generator) -> Setup:
    g = make_gains(cfg)
    sector = _common.spawn_sector(cfg)
    poses = _common.spawn_from_config(cfg, rng)
    events = []
    if cfg["perturb_fraction"] > 0 and cfg["perturb_time"] < cfg["duration"]:
        events.append(Event(cfg["perturb_time"], lambda sim: respawn_far(
            sim, rng, cfg["perturb_fraction"], cfg["respawn_r_min"], cfg["respawn_r_max"],
            sector, cfg["min_spacing"]), name="perturbation"))
    return Setup(poses=poses, gains=g, duration=cfg["duration"], dt=cfg["dt"],
                 record_every=int(cfg["record_every"]), events=events,
                 speed_recovery=str(cfg["speed_recovery"]),
                 meta={"perturb_time": cfg["perturb_time"]})


def summarize(log: LoadedLog, info: dict[str, Any]) -> dict[str, Any]:
    from robotarium_agg.viz.plots import mode_fractions

    fr = mode_fractions(log)
    cfg = log.meta["config"]
    at: dict[str, dict[str, float | None]] = {}
    for t in cfg["report_times"]:
        at[f"{t:g}"] = {k: fraction_at(log, fr[k], t) for k in
                        ("converged", "engaged_or_home", "engaged", "home", "free")}
    p = log["poses"]
    return {
        "n_agents": int(log["mode"].shape[1]),
        "fractions_at": at,
        "definitions": {
            "converged": "mode HOME (stopped inside R_th, category 1) or mode ENGAGED with v = 0 "
                         "(category 2 at rest); the paper's 'engaged' metric",
            "engaged_or_home": "controller mode ENGAGED or HOME",
            "engaged": "controller mode ENGAGED only (raw)",
        },
        "mean_distance_start": mean_distance(p[0, :2]),
        "mean_distance_end": mean_distance(p[-1, :2]),
        "max_converged": float(fr["converged"].max()),
        "min_pair_logged": float(log["min_pair"].min()),
        "min_pair_ever": info["min_pair_ever"],
        "d_phi": log.meta["gains"]["d_phi"],
        "perturbed_agents": sum(e.get("count", 0) for e in info["events"]),
    }


def figures(log: LoadedLog, out: Path, metrics: dict[str, Any]) -> list[Path]:
    from robotarium_agg.viz.plots import stability_figure

    cfg = log.meta["config"]
    t_end = float(log["t"][-1]) + log.meta["dt"] * log.meta["record_every"]
    snaps = [t for t in cfg["snapshot_times"] if t <= t_end + 1e-9] or [float(log["t"][-1])]
    fig = stability_figure(log, snapshot_times=snaps, perturb_time=cfg["perturb_time"])
    return [save(fig, out / "fig4_stability.png")]


run = experiment_runner(NAME, HERE / "fig4_stability.json", DEFAULTS, setup, summarize, figures)


if __name__ == "__main__":
    sys.exit(cli(NAME, HERE / "fig4_stability.json", run))
