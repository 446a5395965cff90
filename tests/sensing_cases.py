"""Sensing test states shared by tests/test_neighbours.py and tests/test_numba_path.py
(importable as pytest puts tests/ on sys.path, like tests/fakes/)."""

from __future__ import annotations

import math

import numpy as np

from robotarium_agg.core import sensing


def tie_state(rng: np.random.Generator, n: int) -> np.ndarray:
    """Positions and headings with exact ties: grid offsets along headings at multiples of
    45 deg (bearings 0, +-45 deg, 180 deg), agents at the target and on the ring, headings
    pointing at or away from the target, coincident agents and signed zeros."""
    xy = np.round(rng.uniform(-12.0, 12.0, (2, n)) * 2) / 2
    alpha = np.round(rng.uniform(-math.pi, math.pi, n) / (math.pi / 4)) * (math.pi / 4)
    k = n // 10
    xy[:, :k] = 0.0                                          # at the target (R = 0)
    xy[0, k:2 * k] = rng.choice([-5.0, 5.0, 0.0], k)         # on the ring R_th = 5 m
    xy[1, k:2 * k] = np.where(xy[0, k:2 * k] == 0.0, 5.0, 0.0)
    xy[:, 2 * k] = xy[:, 2 * k + 1]                          # coincident
    xy[0, 3 * k:3 * k + 3] = -0.0
    alpha[3 * k:4 * k] = np.arctan2(-xy[1, 3 * k:4 * k], -xy[0, 3 * k:4 * k])   # at the target
    alpha[4 * k:5 * k] = np.arctan2(xy[1, 4 * k:5 * k], xy[0, 4 * k:5 * k])     # away from it
    alpha[5 * k] = -0.0
    return np.vstack([xy, alpha])


def sensing_case(rng: np.random.Generator, case: str, trial: int
                 ) -> tuple[np.ndarray, sensing.SensorModel]:
    """One trial's poses and sensor model: ``case`` "random" (200-3000 agents on an 80 m
    square) or "ties" (50-600 agents, :func:`tie_state`); odd trials give per-agent ranges and
    half-angles, every third trial an off-centre target."""
    n = int(rng.integers(200, 3000)) if case == "random" else int(rng.integers(50, 600))
    if case == "random":
        p = np.vstack([rng.uniform(-40.0, 40.0, (2, n)), rng.uniform(-math.pi, math.pi, n)])
    else:
        p = tie_state(rng, n)
    per_agent = bool(trial % 2)
    model = sensing.SensorModel(
        d_c=rng.uniform(1.0, 3.0, n) if per_agent else 2.5,
        delta_c=rng.choice([math.pi / 4, math.pi / 2, math.pi], n) if per_agent else 1.3,
        R_th=5.0, target=(0.0, 0.0) if trial % 3 else (0.5, -0.5))
    return p, model
