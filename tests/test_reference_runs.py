"""The same seed gives the same run, across refactors: every recorded array, bit for bit.

``tests/reference/runs.npz`` was recorded by ``tests/reference/record.py`` with the code before
the package's layout change (open-plane simulator, the adapter on a plane world, the four
Fig. 7 methods, and the Robotarium experiment under rps v1).  Re-record only on purpose.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "reference"
sys.path.insert(0, str(HERE))
from cases import CASES, RPS_CASES  # noqa: E402

RECORDED = np.load(HERE / "runs.npz")


def _check(prefix: str, arrays: dict[str, np.ndarray]) -> None:
    keys = sorted(k.split("/", 1)[1] for k in RECORDED.files if k.startswith(prefix + "/"))
    assert keys, f"no recorded arrays for {prefix}"
    assert sorted(arrays) == keys
    for key in keys:
        want = RECORDED[f"{prefix}/{key}"]
        got = np.asarray(arrays[key])
        assert got.shape == want.shape, f"{prefix}/{key}: shape {got.shape} != {want.shape}"
        np.testing.assert_array_equal(got, want, err_msg=f"{prefix}/{key}")


@pytest.mark.parametrize("name", sorted(CASES))
def test_recorded_run_is_reproduced(name: str) -> None:
    _check(name, CASES[name]())


@pytest.mark.rps
@pytest.mark.parametrize("name", sorted(RPS_CASES))
def test_recorded_rps_run_is_reproduced(name: str) -> None:
    rps = pytest.importorskip("rps")
    from robotarium_agg.robotarium.rps_compat import detect
    if detect().version != "v1":
        pytest.skip("recorded under the PyPI simulator (rps v1)")
    del rps
    _check(f"rps_{name}", RPS_CASES[name]())
