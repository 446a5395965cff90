"""The fused small-swarm step (robotarium_agg/core/fastpath.py) equals the reference path bit for bit.

Random states (seeded numpy generators) with every obstacle kind, per-agent and uniform sensor
models, coincident agents, agents on walls and at O, headings and offsets on the cone's edge,
signed zeros; the law over random measurement sequences; the command pipeline's shortcut on
feasible, saturated and boundary commands; whole adapter runs and policy runs.  Equality is of
the bits (``view`` as integers: signed zeros and NaN positions included).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from robotarium_agg.core import fastpath
from robotarium_agg.core.controller import SwarmController
from robotarium_agg.core.errors import ShapeError, ValueRangeError
from robotarium_agg.core.fastpath import FusedLaw, FusedSensor, fused_supported
from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL, TABLE_I_SIMULATION
from robotarium_agg.core.obstacles import Circle, ObstacleSet, Segment, arena_walls, polygon
from robotarium_agg.core.runner import Runner, SignOnlyPolicy
from robotarium_agg.core.sensing import SensorModel, SignMeasurements, prepare, sense_prepared
from robotarium_agg.robotarium.adapter import AggregationAdapter
from robotarium_agg.robotarium.commands import CommandPipeline, _largest_wheel_sum
from robotarium_agg.robotarium.platform import GTERNAL
from robotarium_agg.robotarium.scenarios import make_scenario

WALLS = ObstacleSet(arena_walls(-1.6, 1.6, -1.0, 1.0))
OBSTACLE_SETS = {
    "none": None,
    "walls": WALLS,
    "triangle+walls": ObstacleSet([polygon([(-0.2, 0.0), (0.2, -0.35), (0.2, 0.35)])]) + WALLS,
    "mixed": ObstacleSet([Circle((0.3, 0.2), 0.2), Segment((0.0, 0.0), (0.5, 0.5)),
                          polygon([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]),
                          Segment((0.1, 0.1), (0.1, 0.1))]),
    "negative zero": ObstacleSet([Segment((-0.0, -0.5), (-0.0, 0.5)),
                                  Segment((-1.0, -0.0), (1.0, 0.0))]) + WALLS,
}


def _bits(a: Any) -> np.ndarray:
    a = np.atleast_1d(np.asarray(a))
    return a.view(np.int64) if a.dtype == np.float64 else a


def assert_same(got: Any, want: Any, what: str) -> None:
    g, w = np.atleast_1d(np.asarray(got)), np.atleast_1d(np.asarray(want))
    assert g.dtype == w.dtype, f"{what}: dtype {g.dtype} != {w.dtype}"
    assert g.shape == w.shape, f"{what}: shape {g.shape} != {w.shape}"
    np.testing.assert_array_equal(_bits(g), _bits(w), err_msg=what)


DETAIL = ("nearest", "nearest_obstacle", "distance", "bearing", "theta", "R",
          "obstacle_distance")
MEAS = ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target")


def assert_same_detail(got: Any, want: Any, what: str) -> None:
    for name in DETAIL:
        assert_same(getattr(got, name), getattr(want, name), f"{what}: {name}")
    for name in MEAS:
        assert_same(getattr(got.measurements, name), getattr(want.measurements, name),
                    f"{what}: {name}")
    # what the fused sensor hands over passes the public record's own validation
    SignMeasurements(*(getattr(got.measurements, name) for name in MEAS))


def random_state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, SensorModel]:
    """Poses in the arena, with the hard cases mixed in; a uniform or per-agent model."""
    p = np.vstack([rng.uniform(-1.7, 1.7, n), rng.uniform(-1.1, 1.1, n),
                   rng.uniform(-4 * np.pi, 4 * np.pi, n)])
    case = rng.integers(0, 6)
    if case == 1 and n > 2:                       # coincident agents
        p[:2, 1] = p[:2, 0]
        p[:2, 2] = p[:2, 0]
    elif case == 2:                               # a grid: exact ties, agents on walls,
        p[:2] = np.round(p[:2] * 5) / 5           # offsets along the cone's edges
        p[2] = np.round(p[2] / (np.pi / 4)) * (np.pi / 4)
    elif case == 3:                               # signed zeros, an agent at O
        p[:2, 0] = 0.0
        p[0, -1] = -0.0
        p[2, 0] = -0.0
    elif case == 4:                               # on the walls and the corners
        p[0, : n // 2] = rng.choice([-1.6, 1.6, 0.0], n // 2)
        p[1, : n // 3] = rng.choice([-1.0, 1.0, -0.0], n // 3)
    per_agent = bool(rng.integers(0, 2))
    if per_agent:
        model = SensorModel(d_c=rng.uniform(0.2, 1.5, n),
                            delta_c=rng.choice([np.pi / 4, np.pi / 2, np.pi, 0.3], n)
                            * rng.choice([1.0, 1.0 - 1e-13], n),
                            R_th=rng.uniform(0.05, 0.5, n), target=(0.1, -0.2))
    else:
        model = SensorModel(d_c=float(rng.choice([0.5, 0.8, 1.6])),
                            delta_c=float(rng.choice([np.pi / 4, np.pi / 2, np.pi, 1.0])),
                            R_th=0.3, target=(0.0, 0.0))
    return p, model


@pytest.mark.parametrize("obstacles", sorted(OBSTACLE_SETS))
def test_fused_sensor_equals_reference_on_random_states(obstacles: str) -> None:
    obs = OBSTACLE_SETS[obstacles]
    rng = np.random.default_rng(sorted(OBSTACLE_SETS).index(obstacles))
    for trial in range(100):
        n = int(rng.integers(1, 24))
        p, model = random_state(rng, n)
        prep = prepare(model, n)
        min_pair = bool(trial % 2)
        want, want_mp = sense_prepared(p, prep, obs, method="pairs", min_pair=min_pair)
        fs = FusedSensor(prep, obs)
        for rep in range(2):  # the buffers are reused: a second call is the same
            got, got_mp = fs.sense(p, min_pair=min_pair)
            what = f"{obstacles} trial {trial} (n={n}) call {rep}"
            assert_same_detail(got, want, what)
            assert_same(np.float64(got_mp), np.float64(want_mp), f"{what}: min_pair")


def _edge_state(delta_c: float) -> np.ndarray:
    """Agent 0 at O heading +x; the others at the cone's edge angles, exactly and by 1 ulp."""
    angles = [delta_c, -delta_c, np.nextafter(delta_c, 0), np.nextafter(delta_c, 4),
              delta_c + 1e-12, -(delta_c + 1e-12), delta_c + 2e-12, 0.0, np.pi, -np.pi]
    xs = [0.0] + [0.5 * math.cos(a) for a in angles]
    ys = [0.0] + [0.5 * math.sin(a) for a in angles]
    return np.vstack([xs, ys, np.zeros(len(xs))])


@pytest.mark.parametrize("delta_c", [np.pi / 4, np.pi / 2, 3 * np.pi / 4, np.pi, 1e-6])
def test_fused_sensor_cone_edges_use_the_exact_bearing(delta_c: float,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    p = _edge_state(delta_c)
    n = p.shape[1]
    calls = []
    exact = FusedSensor._exact_cone

    def counted(self: FusedSensor, *args: Any) -> None:
        calls.append(int(np.count_nonzero(args[0])))
        exact(self, *args)

    monkeypatch.setattr(FusedSensor, "_exact_cone", counted)
    for obs in (None, ObstacleSet([Segment((0.5 * math.cos(delta_c), -1.0),
                                           (0.5 * math.cos(delta_c), 1.0))])):
        prep = prepare(SensorModel(d_c=0.6, delta_c=delta_c, R_th=0.01), n)
        # one agent alone in the middle sees the others one at a time as they are removed
        for k in range(n, 1, -1):
            sub = np.ascontiguousarray(p[:, :k])
            pk = prepare(SensorModel(d_c=0.6, delta_c=delta_c, R_th=0.01), k)
            want, _ = sense_prepared(sub, pk, obs, method="pairs")
            got, _ = FusedSensor(pk, obs).sense(sub)
            assert_same_detail(got, want, f"delta_c={delta_c} k={k} obstacles={obs is not None}")
        del prep
    if delta_c < np.pi:  # offsets within the 1e-9 band of the edge: decided exactly
        assert calls and max(calls) > 0


def test_fused_supported() -> None:
    assert not fused_supported(0, None)
    assert fused_supported(1, WALLS)
    assert fused_supported(2048, None)
    assert not fused_supported(2049, None)
    with pytest.raises(ValueError, match="n: expected"):
        FusedSensor(prepare(SensorModel(d_c=1.0, delta_c=1.0, R_th=1.0), 0))


def _random_meas(rng: np.random.Generator, n: int) -> SignMeasurements:
    in_fov = rng.random(n) < 0.5
    sd = np.where(in_fov, rng.choice([-1, 1], n), 0).astype(np.int8)
    return SignMeasurements(rng.choice([-1, 1], n).astype(np.int8), in_fov, sd,
                            rng.random(n) < 0.2)


@pytest.mark.parametrize("recovery", ["eq20", "authors"])
@pytest.mark.parametrize("enter_ring", [False, True])
@pytest.mark.parametrize("per_agent", [False, True])
def test_fused_law_equals_controller_step(recovery: str, enter_ring: bool,
                                          per_agent: bool) -> None:
    rng = np.random.default_rng(7)
    n = 13
    gains: Any = ROBOTARIUM_GTERNAL
    if per_agent:
        gains = [ROBOTARIUM_GTERNAL.replace(kappa=0.4 + 0.01 * i, lam=ROBOTARIUM_GTERNAL.lam * (1 + i % 3))
                 for i in range(n)]
    ref = SwarmController(gains, n, enter_ring=enter_ring, speed_recovery=recovery)
    fused_c = SwarmController(gains, n, enter_ring=enter_ring, speed_recovery=recovery)
    law = FusedLaw(fused_c)
    t = 0.0
    for k in range(200):
        meas = _random_meas(rng, n)
        t += float(rng.choice([0.033, 0.05, 0.0, 1.7]))
        want = ref.step(meas, t)
        got = law.step(meas, t)
        assert_same(got, want, f"step {k}: command")
        for name in ("mode", "t_switch", "v_switch", "v"):
            assert_same(getattr(fused_c.state, name), getattr(ref.state, name),
                        f"step {k}: {name}")
    assert fused_c._t_last == ref._t_last
    for bad in (t - 1.0, math.nan, math.inf):
        with pytest.raises(ValueRangeError, match="t: expected a finite time") as e_ref:
            ref.step(_random_meas(rng, n), bad)
        with pytest.raises(ValueRangeError) as e_got:
            law.step(_random_meas(rng, n), bad)
        assert str(e_got.value) == str(e_ref.value)


def test_largest_wheel_sum_is_the_threshold() -> None:
    for two_r, wmax in ((0.032, 12.5), (0.03, 10.0), (0.1, 3.3), (1.0, 1.0)):
        s = _largest_wheel_sum(two_r, wmax)
        assert s / two_r <= wmax
        assert math.nextafter(s, math.inf) / two_r > wmax


def _pipeline_inputs(rng: np.random.Generator, n: int) -> list[Any]:
    r, l_, wmax = GTERNAL.wheel_radius, GTERNAL.base_length, GTERNAL.max_wheel_speed
    vmax = GTERNAL.max_linear_speed
    feasible = np.vstack([rng.uniform(-0.1, 0.1, n), rng.uniform(-1.0, 1.0, n)])
    over = np.vstack([rng.uniform(-0.5, 0.5, n), rng.uniform(-30, 30, n)])
    # on the wheel limit: 2 v + l w = 2 r wmax, and one ulp either side
    w_edge = rng.uniform(0, 2, n)
    v_edge = (2 * r * wmax - l_ * w_edge) / 2
    edge = [np.vstack([np.nextafter(v_edge, d), w_edge]) for d in (-1.0, 1.0)]
    edge.append(np.vstack([v_edge, w_edge]))
    speed = np.vstack([np.full(n, vmax), np.zeros(n)])
    speed_up = np.vstack([np.full(n, np.nextafter(vmax, 1.0)), np.zeros(n)])
    signed = np.vstack([np.full(n, -0.0), np.full(n, -0.0)])
    return [feasible, over, *edge, speed, speed_up, signed, np.zeros((2, 0))]


def test_command_pipeline_shortcut_equals_saturation() -> None:
    rng = np.random.default_rng(3)
    for trial in range(40):
        n = int(rng.integers(1, 21))
        ref, fast = CommandPipeline(GTERNAL, fast=False), CommandPipeline(GTERNAL)
        for k, nominal in enumerate(_pipeline_inputs(rng, n)):
            want, want_rec = ref(nominal, np.zeros((3, nominal.shape[1])))
            got, got_rec = fast(nominal.copy(), np.zeros((3, nominal.shape[1])))
            assert_same(got, want, f"trial {trial} input {k}")
            assert_same(got_rec.saturated, want_rec.saturated, f"trial {trial} input {k}")
            assert got is not nominal
        assert fast.saturated_steps == ref.saturated_steps
    # bad input: the same typed errors as without the shortcut
    for bad in (np.array([[np.nan], [0.0]]), np.zeros((3, 2)), [[0.1], [0.2, 0.3]]):
        errors = []
        for pipe in (CommandPipeline(GTERNAL, fast=False), CommandPipeline(GTERNAL)):
            with pytest.raises((ShapeError, ValueRangeError, ValueError)) as e:
                pipe(bad, np.zeros((3, 1)))
            errors.append((type(e.value), str(e.value)))
        assert errors[0] == errors[1]


class PlaneWorld:
    """Unicycle Euler steps of 0.033 s [m, rad]."""

    time_step = 0.033

    def __init__(self, poses: np.ndarray) -> None:
        self.poses = np.array(poses, dtype=float)
        self.v = np.zeros((2, self.poses.shape[1]))

    def get_poses(self) -> np.ndarray:
        return self.poses.copy()

    def set_velocities(self, v: np.ndarray) -> None:
        self.v = np.array(v)

    def step(self) -> None:
        v, w = self.v
        th = self.poses[2]
        self.poses = self.poses + self.time_step * np.vstack([v * np.cos(th), v * np.sin(th), w])


def _adapter_records(scenario: str, fast: bool, steps: int, **kw: Any) -> list[Any]:
    sc = make_scenario(scenario, seed=3)
    world = PlaneWorld(sc.initial_poses)
    ad = AggregationAdapter(world, sc.gains, sc.n, target=sc.target, obstacles=sc.obstacles,
                            enter_ring=sc.enter_ring, fast=fast, **kw)
    recs = [ad.step() for _ in range(steps)]
    return [ad, recs]


@pytest.mark.parametrize("scenario", ["ring", "obstacles", "path_markers"])
def test_adapter_fast_equals_reference(scenario: str) -> None:
    ref_ad, ref = _adapter_records(scenario, False, 250)
    fast_ad, got = _adapter_records(scenario, True, 250)
    assert fast_ad.policy._fused_sensor is not None and fast_ad.policy._fused_law is not None
    assert ref_ad.policy._fused_sensor is None
    for k, (g, w) in enumerate(zip(got, ref, strict=True)):
        for name in ("poses", "mode", "nominal", "saturated", "sent", "min_check_distance"):
            assert_same(getattr(g, name), getattr(w, name), f"{scenario} step {k}: {name}")
        assert g.intervened == w.intervened
        assert_same_detail(g.detail, w.detail, f"{scenario} step {k}")
    assert fast_ad.saturated_steps == ref_ad.saturated_steps
    assert fast_ad.min_check_distance == ref_ad.min_check_distance


def _policy_run(fast: bool, **kw: Any) -> list[Any]:
    rng = np.random.default_rng(11)
    n = 25
    p0 = np.vstack([rng.uniform(-15, 15, n), rng.uniform(-15, 15, n),
                    rng.uniform(-np.pi, np.pi, n)])
    obs = ObstacleSet([Circle((2.0, 3.0), 1.5), Segment((-5.0, -6.0), (5.0, -6.0)),
                       polygon([(6.0, 6.0), (9.0, 6.0), (7.5, 9.0)])])
    policy = SignOnlyPolicy(TABLE_I_SIMULATION, n, obstacles=obs, track_min_pair=True,
                            fast=fast, **kw)
    runner = Runner(PlaneWorld(p0), policy, n=n)
    out = []
    for _ in range(250):
        r = runner.step()
        out.append((r.poses, r.decision.commands, r.decision.mode, r.decision.min_pair,
                    r.decision.detail))
    return out


@pytest.mark.parametrize("kw", [{}, {"remove_within": 4.0}, {"enter_ring": True},
                                {"measurement_transform": lambda m, t: m},
                                {"speed_recovery": "authors"}])
def test_policy_fast_equals_reference(kw: dict[str, Any]) -> None:
    ref, got = _policy_run(False, **kw), _policy_run(True, **kw)
    for k, (g, w) in enumerate(zip(got, ref, strict=True)):
        for i, name in enumerate(("poses", "commands", "mode", "min_pair")):
            assert_same(g[i], w[i], f"{kw} step {k}: {name}")
        assert_same_detail(g[4], w[4], f"{kw} step {k}")


def test_tight_law_with_its_near_sensor_fast_equals_reference() -> None:
    """The tight law's near sensor (its own range and cone) also takes the fused all-pairs
    step: the same commands, modes and records as the reference sensing."""
    from robotarium_agg.core.tight_law import TIGHT_PAPER_SCALE, TightController

    def tight() -> TightController:
        return TightController(TABLE_I_SIMULATION, 25, TIGHT_PAPER_SCALE, dt=0.033)

    ref, got = _policy_run(False, controller=tight()), _policy_run(True, controller=tight())
    for k, (g, w) in enumerate(zip(got, ref, strict=True)):
        for i, name in enumerate(("poses", "commands", "mode", "min_pair")):
            assert_same(g[i], w[i], f"tight step {k}: {name}")
        assert_same_detail(g[4], w[4], f"tight step {k}")


def test_fast_path_is_chosen_only_where_it_applies() -> None:
    g = TABLE_I_SIMULATION
    assert SignOnlyPolicy(g, 20)._fused_law is not None
    assert SignOnlyPolicy(g, 20, fast=False)._fused_sensor is None
    assert SignOnlyPolicy(g, 200)._fused_sensor is None            # auto -> k-d tree
    assert SignOnlyPolicy(g, 200, sensing_method="pairs")._fused_sensor is not None
    assert SignOnlyPolicy(g, 20, sensing_method="kdtree")._fused_sensor is None
    from robotarium_agg.core.tight_law import TIGHT_PAPER_SCALE, TightController
    tight = SignOnlyPolicy(g, 20, controller=TightController(g, 20, TIGHT_PAPER_SCALE, dt=0.05))
    assert tight._fused_sensor is not None and tight._fused_law is None
    assert tight._near_fused_sensor is not None
    assert SignOnlyPolicy(g, 20)._near_fused_sensor is None        # no near sensor


def test_law_choices_follow_the_mode_constants() -> None:
    # FusedLaw picks [v; u] at [:, i, mode_i] of its (2, N, 3) buffer: FREE, ENGAGED, HOME
    from robotarium_agg.core.controller import ENGAGED, FREE, HOME
    assert (FREE, ENGAGED, HOME) == (0, 1, 2)
    assert fastpath._SGN.tolist() == [-1, 1] and fastpath._SGN_DELTA.tolist() == [0, -1, 1]
