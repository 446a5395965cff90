"""Tests of robotarium_agg.robotarium.commands: wheel maps, arc-keeping saturation, barrier safety net."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fakes import fake_rps_v2 as FAKE  # tests/fakes/, on sys.path as pytest runs tests/
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robotarium_agg.core.errors import OptionError, ShapeError, ValueRangeError
from robotarium_agg.robotarium.commands import (
    BarrierSafetyNet,
    saturate_commands,
    saturate_wheels,
    unicycle_from_wheels,
    wheel_speeds,
)

R, WMAX = 0.016, 12.5  # wheel radius (m) and wheel limit (rad/s), both versions
BASES = st.sampled_from([0.105, 0.11])  # v1 and v2 base lengths (m)
speeds = st.floats(-2.0, 2.0, allow_nan=False, allow_subnormal=False)
rates = st.floats(-60.0, 60.0, allow_nan=False, allow_subnormal=False)


def _commands(n: int) -> st.SearchStrategy[tuple[np.ndarray, np.ndarray]]:
    return st.tuples(arrays(np.float64, n, elements=speeds), arrays(np.float64, n, elements=rates))


command_arrays = st.integers(1, 12).flatmap(_commands)


# ----------------------------------------------------------------------------------------------
# reference values
# ----------------------------------------------------------------------------------------------

def test_facts_v2_example_keeps_the_arc() -> None:
    """(v, w) = (0.2, 3.0) with l = 0.11 (robotarium-facts.md §3.1)."""
    wl, wr = wheel_speeds(0.2, 3.0, wheel_radius=R, base_length=0.11)
    assert (float(wl), float(wr)) == pytest.approx((2.1875, 22.8125))
    v, w = saturate_wheels(0.2, 3.0, wheel_radius=R, base_length=0.11, max_wheel_speed=WMAX)
    s = 12.5 / 22.8125
    assert (float(v), float(w)) == pytest.approx((0.2 * s, 3.0 * s), rel=1e-9)
    assert float(w) / float(v) == pytest.approx(15.0, rel=1e-12)  # same arc
    wl, wr = wheel_speeds(v, w, wheel_radius=R, base_length=0.11)
    assert float(wr) == pytest.approx(12.5, rel=1e-9) and float(wr) <= 12.5
    # what per-wheel clipping (rps v2's step) does instead: (0.1175, 1.5), a wider arc
    wl_c, wr_c = np.clip(wheel_speeds(0.2, 3.0, wheel_radius=R, base_length=0.11), -12.5, 12.5)
    v_c, w_c = unicycle_from_wheels(wl_c, wr_c, wheel_radius=R, base_length=0.11)
    assert (float(v_c), float(w_c)) == pytest.approx((0.1175, 1.5))
    assert float(w_c) / float(v_c) != pytest.approx(15.0)


def test_pure_rotation_limit() -> None:
    """Pure rotation: max |w| = 2 r wmax / l = 3.636 rad/s for l = 0.11 (facts §3.1)."""
    v, w = saturate_wheels(0.0, 10.0, wheel_radius=R, base_length=0.11, max_wheel_speed=WMAX)
    assert float(v) == 0.0 and float(w) == pytest.approx(2 * R * WMAX / 0.11)


def test_linear_speed_limit_scales_w_too() -> None:
    v, w = saturate_wheels(np.array([0.4, -0.3]), np.array([0.0, 0.1]), wheel_radius=R,
                           base_length=0.11, max_wheel_speed=100.0, max_linear_speed=0.2)
    assert np.abs(v).max() <= 0.2
    assert v[1] / w[1] == pytest.approx(-3.0)


def test_inputs_not_modified_and_shapes() -> None:
    v0, w0 = np.array([0.3, 0.0]), np.array([4.0, -9.0])
    v, w = saturate_wheels(v0, w0, wheel_radius=R, base_length=0.11, max_wheel_speed=WMAX)
    np.testing.assert_array_equal(v0, [0.3, 0.0])
    np.testing.assert_array_equal(w0, [4.0, -9.0])
    assert v.shape == w.shape == (2,)
    dxu = saturate_commands(np.vstack([v0, w0]), wheel_radius=R, base_length=0.11,
                            max_wheel_speed=WMAX)
    np.testing.assert_array_equal(dxu, np.vstack([v, w]))


def test_validation_errors() -> None:
    kw: dict[str, Any] = dict(wheel_radius=R, base_length=0.11, max_wheel_speed=WMAX)
    with pytest.raises(ShapeError):
        saturate_wheels(np.zeros(3), np.zeros(2), **kw)
    with pytest.raises(ShapeError):
        saturate_wheels(np.zeros((2, 2)), np.zeros((2, 2)), **kw)
    with pytest.raises(ValueRangeError):
        saturate_wheels(np.array([np.nan]), np.array([0.0]), **kw)
    with pytest.raises(ValueRangeError):
        saturate_wheels(0.1, 0.0, wheel_radius=R, base_length=0.11, max_wheel_speed=0.0)
    with pytest.raises(ValueRangeError):
        wheel_speeds(0.1, 0.0, wheel_radius=-R, base_length=0.11)
    with pytest.raises(ShapeError):
        saturate_commands(np.zeros((3, 2)), **kw)


# ----------------------------------------------------------------------------------------------
# properties
# ----------------------------------------------------------------------------------------------

def wheel_property(test):  # type: ignore[no-untyped-def]
    """A hypothesis property over random commands and base lengths (120 examples)."""
    return settings(max_examples=120, deadline=None)(given(command_arrays, BASES)(test))


def _saturated(cmd: tuple[np.ndarray, np.ndarray], base: float) -> tuple[np.ndarray, ...]:
    """The drawn commands and their wheel saturation: (v0, w0, v, w)."""
    v0, w0 = cmd
    v, w = saturate_wheels(v0, w0, wheel_radius=R, base_length=base, max_wheel_speed=WMAX)
    return v0, w0, v, w


@wheel_property
def test_saturated_commands_respect_wheel_limits(cmd: tuple[np.ndarray, np.ndarray],
                                                 base: float) -> None:
    _, _, v, w = _saturated(cmd, base)
    wl, wr = wheel_speeds(v, w, wheel_radius=R, base_length=base)
    assert np.all(np.abs(wl) <= WMAX) and np.all(np.abs(wr) <= WMAX)
    # also with rps's own operation order, (1/(2r)) * (2v -/+ l w)
    k = 1.0 / (2.0 * R)
    assert np.all(np.abs(k * (2 * v - base * w)) <= WMAX)
    assert np.all(np.abs(k * (2 * v + base * w)) <= WMAX)
    assert np.all(np.abs(v) <= WMAX * R)


@wheel_property
def test_saturation_never_raises_v_nor_flips_signs(cmd: tuple[np.ndarray, np.ndarray],
                                                   base: float) -> None:
    v0, w0, v, w = _saturated(cmd, base)
    assert np.all(np.abs(v) <= np.abs(v0))
    assert np.all(np.abs(w) <= np.abs(w0))
    np.testing.assert_array_equal(np.sign(w), np.sign(w0))
    np.testing.assert_array_equal(np.sign(v), np.sign(v0))


@wheel_property
def test_saturation_keeps_the_arc(cmd: tuple[np.ndarray, np.ndarray], base: float) -> None:
    v0, w0, v, w = _saturated(cmd, base)
    pos = v0 > 1e-6  # the arc w/v (curvature, rad/m) is unchanged
    np.testing.assert_allclose(w[pos] / v[pos], w0[pos] / v0[pos], rtol=1e-12)
    # and (v, w) stays parallel to (v0, w0) for every command, v0 <= 0 included
    s = np.where(v0 != 0, v / np.where(v0 != 0, v0, 1.0), w / np.where(w0 != 0, w0, 1.0))
    np.testing.assert_allclose(np.vstack([v, w]), s * np.vstack([v0, w0]), rtol=1e-12,
                               atol=1e-15)


@wheel_property
def test_saturation_is_tight_and_idempotent(cmd: tuple[np.ndarray, np.ndarray],
                                            base: float) -> None:
    v0, w0, v, w = _saturated(cmd, base)
    wl0, wr0 = wheel_speeds(v0, w0, wheel_radius=R, base_length=base)
    feasible = np.maximum(np.abs(wl0), np.abs(wr0)) <= WMAX
    np.testing.assert_array_equal(v[feasible], v0[feasible])  # feasible: untouched
    np.testing.assert_array_equal(w[feasible], w0[feasible])
    wl, wr = wheel_speeds(v, w, wheel_radius=R, base_length=base)
    peak = np.maximum(np.abs(wl), np.abs(wr))
    np.testing.assert_allclose(peak[~feasible], WMAX, rtol=1e-9)  # scaled just to the limit
    v2, w2 = saturate_wheels(v, w, wheel_radius=R, base_length=base, max_wheel_speed=WMAX)
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(w2, w)


@settings(max_examples=200, deadline=None)
@given(command_arrays, BASES)
def test_wheel_map_round_trip(cmd: tuple[np.ndarray, np.ndarray], base: float) -> None:
    v0, w0 = cmd
    wl, wr = wheel_speeds(v0, w0, wheel_radius=R, base_length=base)
    v, w = unicycle_from_wheels(wl, wr, wheel_radius=R, base_length=base)
    np.testing.assert_allclose(v, v0, atol=1e-12)
    np.testing.assert_allclose(w, w0, atol=1e-10)


# ----------------------------------------------------------------------------------------------
# barrier safety net (on the fake v2 surface, and on the real rps when installed)
# ----------------------------------------------------------------------------------------------


FAR = np.array([[-1.0, 0.0, 1.0], [0.0, 0.5, 0.0], [0.0, 1.0, math.pi]])
FEASIBLE = np.array([[0.1, 0.05, 0.15], [0.5, -1.0, 0.0]])


def test_safety_net_fake_v2_counts(monkeypatch: pytest.MonkeyPatch) -> None:
    state = FAKE.install(monkeypatch)
    net = BarrierSafetyNet()
    name, kw = state["calls"][-1]
    assert name == "create_si_barrier_certificate_with_boundary"
    assert kw["magnitude_limit"] == pytest.approx(0.2 / math.cos(math.pi / 8))  # octagon inradius 0.2
    assert kw["safety_radius"] == 0.18 and kw["barrier_gain"] == 150.0
    out = net(FEASIBLE, FAR)
    np.testing.assert_allclose(out, FEASIBLE, atol=1e-12)
    assert (net.stats.calls, net.stats.steps_changed, net.stats.commands_changed) == (1, 0, 0)
    state["fail_qp"] = True
    with pytest.warns(Warning, match="QP failed"):
        out = net(FEASIBLE, FAR)
    np.testing.assert_array_equal(out, 0.0)
    assert net.stats.qp_failures == 1 and net.stats.steps_changed == 1
    assert net.stats.commands_changed == 3
    net.reset_stats()
    assert net.stats.calls == 0


def test_safety_net_resaturates_and_counts(monkeypatch: pytest.MonkeyPatch) -> None:
    FAKE.install(monkeypatch)

    def push(dxi: np.ndarray, points: np.ndarray) -> np.ndarray:
        out = dxi.copy()
        out[:, 0] = [0.0, 0.5]  # sideways and far too fast for the wheels
        return out

    net = BarrierSafetyNet(barrier_fn=push, tolerance=1e-3)
    out = net(FEASIBLE, FAR)
    wl, wr = wheel_speeds(out[0], out[1], wheel_radius=R, base_length=0.11)
    assert np.max(np.maximum(np.abs(wl), np.abs(wr))) <= WMAX
    np.testing.assert_allclose(out[:, 1:], FEASIBLE[:, 1:], atol=1e-12)
    assert net.stats.commands_changed == 1 and net.stats.steps_changed == 1
    assert net.stats.max_change > 0.01
    with pytest.raises(OptionError):
        BarrierSafetyNet(kind="uni")
    with pytest.raises(OptionError):
        BarrierSafetyNet(kind="si", boundary_points=(-1, 1, -1, 1))
    with pytest.raises(ShapeError):
        net(FEASIBLE, FAR[:, :2])


@pytest.mark.rps
def test_safety_net_real_rps() -> None:
    pytest.importorskip("rps")
    net = BarrierSafetyNet()
    out = net(FEASIBLE, FAR)
    # far apart, the certificate changes nothing that matters: measured (rps v1, 0.0.0) at most
    # 4.7e-5 m/s on v and 8.4e-4 rad/s on omega (the QP's tolerance, through the unicycle map)
    np.testing.assert_allclose(out[0], FEASIBLE[0], atol=1e-3)  # [m/s]
    np.testing.assert_allclose(out[1], FEASIBLE[1], atol=5e-3)  # [rad/s]
    assert net.stats.commands_changed == 0
    head_on = np.array([[-0.12, 0.12], [0.0, 0.0], [0.0, math.pi]])
    fast = np.array([[0.2, 0.2], [0.0, 0.0]])
    out = net(fast, head_on)
    assert net.stats.steps_changed == 1 and net.stats.commands_changed >= 1
    assert np.all(out[0] < 0.2 - 0.01)
    wl, wr = wheel_speeds(out[0], out[1], wheel_radius=net.wheel_radius,
                          base_length=net.base_length)
    assert np.max(np.maximum(np.abs(wl), np.abs(wr))) <= WMAX
