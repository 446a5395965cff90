"""Fault and noise models (core/faults.py): statistics against parameters, determinism, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotarium_agg.core.controller import GainArrays
from robotarium_agg.core.errors import OptionError, ValueRangeError
from robotarium_agg.core.faults import (
    ActuationNoise,
    ConeDetection,
    DeadRobots,
    Fault,
    Latency,
    PoseNoise,
    SignFlips,
    SpeedSpread,
    bind_all,
)
from robotarium_agg.core.gains import ROBOTARIUM_GTERNAL, TABLE_I_SIMULATION
from robotarium_agg.core.sensing import SignMeasurements

N = 4000


def _meas(rng: np.random.Generator, n: int = N, p_fov: float = 0.5) -> SignMeasurements:
    fov = rng.random(n) < p_fov
    return SignMeasurements(sgn_theta_dot=np.where(rng.random(n) < 0.5, -1, 1).astype(np.int8),
                            in_fov=fov,
                            sgn_delta=np.where(fov, np.where(rng.random(n) < 0.5, -1, 1), 0).astype(np.int8),
                            inside_target=rng.random(n) < 0.3)


def _in_band(count: int, trials: int, p: float, z: float = 5.0) -> bool:
    """``count`` within z binomial standard deviations of ``trials * p``."""
    sd = math.sqrt(trials * p * (1 - p))
    return abs(count - trials * p) <= z * sd + 1e-9


@pytest.mark.parametrize("bit", ["theta_dot", "in_cone", "sgn_delta", "in_ring"])
def test_each_bit_flips_at_its_own_rate_and_no_other(bit: str) -> None:
    rng = np.random.default_rng(1)
    m = _meas(rng)
    p = 0.07
    out = SignFlips(**{bit: p}).apply(m, np.random.default_rng(2))
    flipped = {"theta_dot": out.sgn_theta_dot != m.sgn_theta_dot,
               "in_cone": out.in_fov != m.in_fov,
               "sgn_delta": m.in_fov & out.in_fov & (out.sgn_delta != m.sgn_delta),
               "in_ring": out.inside_target != m.inside_target}
    trials = int(m.in_fov.sum()) if bit == "sgn_delta" else N
    assert _in_band(int(flipped[bit].sum()), trials, p)
    for other, f in flipped.items():
        if other != bit and not (bit == "in_cone" and other == "sgn_delta"):
            assert not f.any(), other
    # the record's convention holds after any flip
    assert np.all(out.sgn_delta[~out.in_fov] == 0)
    assert np.all(np.abs(out.sgn_delta[out.in_fov]) == 1)


def test_cone_flip_that_creates_a_detection_has_a_fair_side() -> None:
    m = _meas(np.random.default_rng(3), p_fov=0.0)
    out = SignFlips(in_cone=0.5).apply(m, np.random.default_rng(4))
    sides = out.sgn_delta[out.in_fov]
    assert _in_band(int((sides > 0).sum()), len(sides), 0.5)


def test_cone_false_negatives_and_positives_at_their_rates() -> None:
    m = _meas(np.random.default_rng(5))
    out = ConeDetection(false_negative=0.05, false_positive=0.02).apply(m, np.random.default_rng(6))
    missed = m.in_fov & ~out.in_fov
    phantom = ~m.in_fov & out.in_fov
    assert _in_band(int(missed.sum()), int(m.in_fov.sum()), 0.05)
    assert _in_band(int(phantom.sum()), int((~m.in_fov).sum()), 0.02)
    kept = m.in_fov & out.in_fov
    assert np.array_equal(out.sgn_delta[kept], m.sgn_delta[kept])
    assert np.array_equal(out.sgn_theta_dot, m.sgn_theta_dot)
    assert np.array_equal(out.inside_target, m.inside_target)


def test_pose_noise_has_its_standard_deviations_and_wraps_heading() -> None:
    p = np.zeros((3, N))
    p[2] = np.pi - 1e-3
    before = p.copy()
    out = PoseNoise(sigma_position=0.02, sigma_heading=0.1).apply(p, np.random.default_rng(7))
    for row, sigma in ((0, 0.02), (1, 0.02)):
        assert abs(out[row].std() / sigma - 1) < 0.05 and abs(out[row].mean()) < 5 * sigma / math.sqrt(N)
    assert np.all((out[2] > -np.pi) & (out[2] <= np.pi))
    dev = np.angle(np.exp(1j * (out[2] - p[2])))
    assert abs(dev.std() / 0.1 - 1) < 0.05
    assert np.array_equal(p, before)  # input untouched


def test_actuation_noise_relative_and_additive() -> None:
    c = np.vstack([np.full(N, 0.1), np.full(N, 1.0)])
    out = ActuationNoise(relative=0.1).apply(c, np.random.default_rng(8))
    assert abs(out[1].std() / 0.1 - 1) < 0.05 and abs(out[1].mean() - 1.0) < 0.01
    assert abs(out[0].std() / 0.01 - 1) < 0.05
    z = np.zeros((2, N))
    out = ActuationNoise(sigma_v=0.01, sigma_w=0.2).apply(z, np.random.default_rng(9))
    assert np.all(out[0] >= 0)                               # never reverses
    assert abs(out[1].std() / 0.2 - 1) < 0.05
    assert abs((out[0] > 0).mean() - 0.5) < 0.05             # half of N(0, s) clipped at 0


def test_speed_spread_within_remark_2() -> None:
    s = SpeedSpread(spread=0.3)
    gl = s.gains(ROBOTARIUM_GTERNAL, 200, np.random.default_rng(10))
    v = np.array([g.v_max for g in gl])
    assert v.max() <= ROBOTARIUM_GTERNAL.v_max + 1e-15
    lo = ROBOTARIUM_GTERNAL.v_max * 0.7 / 1.3
    assert v.min() >= lo - 1e-15 and v.min() < lo + 0.01 * ROBOTARIUM_GTERNAL.v_max
    assert all(g.v_bar == v.max() for g in gl)
    GainArrays.from_gains(gl, 200)                           # the controller accepts them
    assert SpeedSpread().gains(TABLE_I_SIMULATION, 3, np.random.default_rng(0)) == [TABLE_I_SIMULATION] * 3


def test_latency_returns_the_measurement_of_k_steps_ago() -> None:
    rng = np.random.default_rng(11)
    ms = [_meas(rng, n=5) for _ in range(8)]
    f = Latency(steps=3).bind(5, np.random.default_rng(0)).measurement_transform
    assert f is not None
    got = [f(m, 0.05 * i) for i, m in enumerate(ms)]
    assert got[:3] == [ms[0]] * 3
    assert got[3:] == ms[:5]
    assert Latency(steps=0).bind(5, np.random.default_rng(0)).measurement_transform is None


def test_dead_robots_stop_and_are_counted() -> None:
    h = DeadRobots(fraction=0.1).bind(200, np.random.default_rng(12))
    assert int((~h.alive).sum()) == 20
    assert h.command_transform is not None
    out = h.command_transform(np.ones((2, 200)), 0.0)
    assert np.all(out[:, ~h.alive] == 0) and np.all(out[:, h.alive] == 1)


def test_same_seed_same_corruption_and_bind_all_is_independent_per_fault() -> None:
    m = _meas(np.random.default_rng(13))
    faults: list[Fault] = [SignFlips(theta_dot=0.1, in_cone=0.1), ConeDetection(false_negative=0.2),
              DeadRobots(fraction=0.3)]
    a = bind_all(faults, N, np.random.default_rng(14))
    b = bind_all(faults, N, np.random.default_rng(14))
    assert a.measurement_transform is not None and b.measurement_transform is not None
    ma, mb = a.measurement_transform(m, 0.0), b.measurement_transform(m, 0.0)
    for name in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
        assert np.array_equal(getattr(ma, name), getattr(mb, name))
    assert np.array_equal(a.alive, b.alive)
    c = bind_all(faults, N, np.random.default_rng(15))
    assert not np.array_equal(c.alive, a.alive)
    # a fault's draws do not depend on the faults after it
    only = bind_all(faults[:1], N, np.random.default_rng(14))
    assert only.measurement_transform is not None
    assert np.array_equal(only.measurement_transform(m, 0.0).sgn_theta_dot, ma.sgn_theta_dot)


@pytest.mark.parametrize("make, name", [
    (lambda: SignFlips(theta_dot=1.5), "theta_dot"),
    (lambda: SignFlips(in_ring=-0.1), "in_ring"),
    (lambda: SignFlips(sgn_delta=float("nan")), "sgn_delta"),
    (lambda: ConeDetection(false_positive="x"), "false_positive"),  # type: ignore[arg-type]
    (lambda: PoseNoise(sigma_position=-1.0), "sigma_position"),
    (lambda: PoseNoise(sigma_heading=float("inf")), "sigma_heading"),
    (lambda: ActuationNoise(relative=-0.1), "relative"),
    (lambda: SpeedSpread(spread=1.0), "spread"),
    (lambda: Latency(steps=1.5), "steps"),  # type: ignore[arg-type]
    (lambda: Latency(steps=-1), "steps"),
    (lambda: DeadRobots(fraction=2.0), "fraction"),
])
def test_bad_parameters_are_refused_by_name(make, name: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueRangeError, match=name):
        make()


def test_bind_needs_a_generator() -> None:
    with pytest.raises(OptionError, match="rng"):
        SignFlips(theta_dot=0.1).bind(3, 0)  # type: ignore[arg-type]
    with pytest.raises(OptionError, match="rng"):
        bind_all([DeadRobots(fraction=0.1)], 3, np.random.RandomState(0))  # type: ignore[arg-type]


@pytest.mark.parametrize("fault", [SignFlips(theta_dot=0.3, in_cone=0.3, sgn_delta=0.3, in_ring=0.3),
                                   SignFlips(in_cone=1.0), ConeDetection(false_negative=0.4,
                                                                         false_positive=0.4)])
def test_corrupted_records_pass_the_public_constructors_checks(fault: Fault) -> None:
    """The models build their records without the constructor's checks: every one must pass
    them (signs in {-1, +1}, sgn delta 0 exactly where the cone is empty, bool bits, (N,))."""
    rng = np.random.default_rng(7)
    hook = fault.bind(N, np.random.default_rng(8)).measurement_transform
    assert hook is not None
    for k in range(20):
        out = hook(_meas(rng, p_fov=0.1 + 0.04 * k), 0.05 * k)
        again = SignMeasurements(sgn_theta_dot=out.sgn_theta_dot, in_fov=out.in_fov,
                                 sgn_delta=out.sgn_delta, inside_target=out.inside_target)
        for name in ("sgn_theta_dot", "in_fov", "sgn_delta", "inside_target"):
            a, b = getattr(out, name), getattr(again, name)
            assert a.dtype == b.dtype and np.array_equal(a, b) and not a.flags.writeable
