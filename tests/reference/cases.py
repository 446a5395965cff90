"""Runs recorded before the package's layout change, replayed by ``tests/test_reference_runs.py``.

Each case returns a dict of arrays; ``record.py`` saved them to ``runs.npz`` with the code as it
was, and the test asserts the current code reproduces every array bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL, TABLE_I_SIMULATION
from robotarium_agg.core.obstacles import Circle, ObstacleSet, Segment
from robotarium_agg.robotarium.adapter import AggregationAdapter
from robotarium_agg.robotarium.scenarios import make_scenario
from robotarium_agg.sim.world import SwarmSim, spawn_annulus
from robotarium_agg.studies.comparison import ComparisonSpec, initial_poses, run_method


class PlaneWorld:
    """Unicycle Euler steps of 0.033 s, no collision model: the tests' plane backend."""

    time_step = 0.033

    def __init__(self, poses: np.ndarray) -> None:
        self.poses = np.array(poses, dtype=float)
        self.sent: list[np.ndarray] = []

    def get_poses(self) -> np.ndarray:
        return self.poses.copy()

    def set_velocities(self, v: np.ndarray) -> None:
        self.sent.append(np.array(v))

    def step(self) -> None:
        v, w = self.sent[-1]
        th = self.poses[2]
        self.poses = self.poses + self.time_step * np.vstack([v * np.cos(th), v * np.sin(th), w])


def _sim_trace(sim: SwarmSim, steps: int, every: int, respawn_at: int | None = None,
               rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
    poses, modes, v, mp = [], [], [], []
    for k in range(steps):
        if respawn_at is not None and k == respawn_at and rng is not None:
            idx = np.arange(0, sim.n, 5)
            sim.respawn(idx, spawn_annulus(len(idx), 25.0, 30.0, rng))
        rec = sim.step()
        mp.append(rec.min_pair)
        if k % every == 0:
            poses.append(sim.poses.copy())
            modes.append(sim.controller.state.mode.copy())
            v.append(sim.controller.state.v.copy())
    return {"poses": np.array(poses), "mode": np.array(modes), "v": np.array(v),
            "min_pair": np.array(mp), "min_pair_ever": np.array(sim.min_pair_ever)}


def case_sim_table1() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    p0 = spawn_annulus(40, 10.0, 30.0, rng, min_spacing=TABLE_I_SIMULATION.d_c)
    return _sim_trace(SwarmSim(TABLE_I_SIMULATION, p0, dt=0.05), 300, 10)


def case_sim_obstacles_respawn() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    p0 = spawn_annulus(30, 12.0, 25.0, rng, min_spacing=TABLE_I_SIMULATION.d_c,
                       sector=(0.0, np.pi))
    obs = ObstacleSet([Segment((-8.0, 6.0), (8.0, 6.0)), Circle((5.0, 12.0), 2.0)])
    sim = SwarmSim(TABLE_I_SIMULATION, p0, dt=0.05, obstacles=obs)
    return _sim_trace(sim, 300, 10, respawn_at=150, rng=rng)


def case_sim_enter_ring_removed() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(5)
    p0 = spawn_annulus(30, 8.0, 20.0, rng, min_spacing=TABLE_I_SIMULATION.d_c)
    sim = SwarmSim(TABLE_I_SIMULATION, p0, dt=0.05, enter_ring=True, remove_at_target=1.0,
                   sensing_method="pairs")
    out = _sim_trace(sim, 300, 10)
    out["removed"] = sim.removed.copy()
    return out


def _adapter_trace(ad: AggregationAdapter, steps: int) -> dict[str, np.ndarray]:
    sent, poses, mode = [], [], []
    for _ in range(steps):
        rec = ad.step()
        sent.append(rec.sent)
        poses.append(rec.poses)
        mode.append(rec.mode)
    return {"sent": np.array(sent), "poses": np.array(poses), "mode": np.array(mode),
            "min_check": np.array(ad.min_check_distance)}


def case_adapter_plane_ring() -> dict[str, np.ndarray]:
    sc = make_scenario("ring", n=12, seed=1)
    world = PlaneWorld(sc.initial_poses)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring)
    return _adapter_trace(ad, 400)


def case_adapter_plane_obstacles() -> dict[str, np.ndarray]:
    sc = make_scenario("obstacles", seed=2)
    world = PlaneWorld(sc.initial_poses)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring)
    return _adapter_trace(ad, 400)


def case_adapter_plane_per_agent_gains() -> dict[str, np.ndarray]:
    sc = make_scenario("ring", n=8, seed=4)
    gains = [ROBOTARIUM_GTERNAL.replace(kappa=0.4 + 0.01 * i) for i in range(8)]
    world = PlaneWorld(sc.initial_poses)
    ad = AggregationAdapter(world, gains, 8, target=sc.target)
    return _adapter_trace(ad, 300)


def _method_trace(method: str) -> dict[str, np.ndarray]:
    spec = ComparisonSpec.from_dict({"gains": "TABLE_I_SIMULATION", "dt": 0.05,
                                     "duration": 6.0,
                                     "spawn": {"r_min": 10.0, "r_max": 20.0,
                                               "sector_deg": [0.0, 180.0],
                                               "min_spacing": 2.5}}, n=25)
    p0 = initial_poses(spec, np.random.default_rng(7))
    run = run_method(method, spec, p0)
    return {"mean_distance": run.mean_distance, "min_pair": run.min_pair,
            "final_positions": run.final_positions, "distances": run.distances}


def case_method_sign_only() -> dict[str, np.ndarray]:
    return _method_trace("sign_only")


def case_method_barrier() -> dict[str, np.ndarray]:
    return _method_trace("barrier")


def case_method_gazi_passino() -> dict[str, np.ndarray]:
    return _method_trace("gazi_passino")


def case_method_leccese() -> dict[str, np.ndarray]:
    return _method_trace("leccese")


def _robustness(fault: str, level: float, method: str, n: int, seed: int) -> dict[str, np.ndarray]:
    """The robustness study's run (its own loop when recorded, the runner since)."""
    from robotarium_agg.studies.robustness import RobustnessRun, simulate
    return {k: np.asarray(v)
            for k, v in simulate(RobustnessRun(fault, level, method, n, seed, 10.0)).items()}


def case_robustness_latency_ours() -> dict[str, np.ndarray]:
    return _robustness("latency", 0.2, "ours", 6, 0)


def case_robustness_pose_position_paper() -> dict[str, np.ndarray]:
    return _robustness("pose_position", 0.5, "paper", 6, 2)


def case_robustness_dead_paper() -> dict[str, np.ndarray]:
    return _robustness("dead", 0.3, "paper", 8, 4)


def case_robustness_actuation_ours() -> dict[str, np.ndarray]:
    return _robustness("actuation", 0.3, "ours", 6, 5)


def case_gauci_sensor_range() -> dict[str, np.ndarray]:
    """GauciSim, 12 robots, bounded line of sight (5 m), 300 steps of the Fig. 7 dt."""
    from robotarium_agg.baselines.gauci import GauciParams, GauciSim
    spec = ComparisonSpec(n=12)
    sim = GauciSim(initial_poses(spec, np.random.default_rng(1)),
                   GauciParams.paper_scale(spec.d_phi, spec.v_max, sensor_range=5.0), spec.dt)
    trace = []
    for k in range(300):
        sim.step()
        if k % 50 == 49:
            trace.append(sim.poses.copy())
    return {"poses": np.array(trace), "t": np.asarray(sim.t)}


def _experiment_trace(method: str) -> dict[str, np.ndarray]:
    """The Robotarium experiment in the installed rps (v1 in CI), no files kept."""
    import tempfile

    from robotarium_agg.io.runlog import load_log
    from robotarium_agg.robotarium.experiment import run_experiment

    sc = make_scenario("ring", n=10, seed=0)
    with tempfile.TemporaryDirectory() as d:
        run_experiment(sc, d, duration=8.0, method=method)
        log = load_log(Path(d) / "log")
    return {"poses": log.arrays["poses"], "sent": log.arrays["sent"],
            "mode": log.arrays["mode"]}


def rps_case_experiment_paper() -> dict[str, np.ndarray]:
    return _experiment_trace("paper")


def rps_case_experiment_barrier() -> dict[str, np.ndarray]:
    return _experiment_trace("barrier")


CASES = {name[len("case_"):]: fn for name, fn in sorted(globals().items())
         if name.startswith("case_") and callable(fn)}
#: Cases that need the Robotarium simulator (the recording used the PyPI v1 API).
RPS_CASES = {name[len("rps_case_"):]: fn for name, fn in sorted(globals().items())
             if name.startswith("rps_case_") and callable(fn)}
