"""The paper experiments (experiments/paper/*) in reduced form, checking the qualitative claims.

Each runs headless in a temporary directory with fewer agents and a shorter time than the paper
(the JSON configs hold the paper-size settings; ``@pytest.mark.slow`` runs those).  The claims:

* Fig. 4 (section IV-A): the swarm aggregates (mean distance to O falls), the converged fraction
  (HOME, or ENGAGED with v = 0) rises, and recovers after the perturbation; no pair ever closer
  than d_phi (Lemma 2, eq. 14);
* Fig. 5: one agent of each kind is found in the log and its Lyapunov function is computed;
* Fig. 6 (section IV-B): with path markers and with extended obstacles the minimum agent-obstacle
  distance over every step stays >= d_phi;
* enter-ring (section IV-A): every agent reaches O, i.e. enters R_th at least once (a swarm of
  20; at 50 agents and more it does not hold in our runs, see docs/paper-results.md);
* Ctrl-C leaves a readable partial log and a metrics.json marked incomplete.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from robotarium_agg.core.errors import OptionError
from robotarium_agg.io.runlog import load_log

PAPER = Path(__file__).resolve().parents[1] / "experiments" / "paper"


def _load(name: str) -> ModuleType:
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, PAPER / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


D_PHI = 0.5  # m, Table I simulation row


def _pngs_ok(out: Path, metrics: dict[str, Any]) -> None:
    assert metrics["figures"], "no figure written"
    for f in metrics["figures"]:
        data = (out / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"


def test_fig4_reduced_aggregates_and_recovers(tmp_path: Path) -> None:
    fig4 = _load("fig4_stability")
    m = fig4.run(seed=3, out=tmp_path, progress=False, overrides=dict(
        n_agents=120, spawn_r_min=20.0, spawn_r_max=42.0, respawn_r_min=45.0, respawn_r_max=60.0,
        duration=90.0, perturb_time=60.0, report_times=[58.0, 90.0],
        snapshot_times=[0.0, 30.0, 58.0, 62.0, 90.0]))
    assert m["complete"] is True
    assert m["mean_distance_end"] < 0.6 * m["mean_distance_start"]
    lg = load_log(tmp_path / "log")
    from robotarium_agg.viz.plots import mode_fractions

    fr = mode_fractions(lg)
    t = fr["t"]
    early = fr["converged"][t < 5].mean()
    before = m["fractions_at"]["58"]["converged"]
    assert early < 0.2 < before  # converged fraction rises
    after = fr["converged"][(t > 60) & (t < 63)].min()
    assert after < before  # the perturbation knocks agents out ...
    assert m["fractions_at"]["90"]["converged"] > after  # ... and they come back
    assert m["perturbed_agents"] == 24
    # definitions are nested: engaged <= engaged_or_home and converged <= engaged_or_home
    assert np.all(fr["engaged"] <= fr["engaged_or_home"] + 1e-12)
    assert np.all(fr["converged"] <= fr["engaged_or_home"] + 1e-12)
    assert m["min_pair_ever"] >= D_PHI  # every step, not only the logged ones
    assert np.all(lg["min_pair"] >= D_PHI)
    assert lg.meta["completed"] is True
    _pngs_ok(tmp_path, m)


def test_fig5_reduced_finds_three_kinds(tmp_path: Path) -> None:
    fig5 = _load("fig5_lyapunov")
    m = fig5.run(seed=1, out=tmp_path, progress=False, overrides=dict(duration=25.0))
    assert m["complete"] is True
    assert set(m["chosen"]) == {"a", "b", "c"}, m["missing_kinds"]
    lg = load_log(tmp_path / "log")
    mode = lg["mode"]
    a, b, c = (m["chosen"][k]["agent"] for k in "abc")
    assert mode[-1, a] == 2 and mode[-1, c] == 2  # (a), (c) end home (C1)
    assert mode[-1, b] == 1 and lg["v"][-1, b] == 0  # (b) engaged at rest (C2)
    assert m["chosen"]["c"]["switches"] >= 4 > m["chosen"]["a"]["switches"]
    from robotarium_agg.viz.plots import lyapunov_series

    _, V, _ = lyapunov_series(lg, a)
    assert np.all(V >= -1e-9)
    assert V[-1] < V[0]  # (a): the free-mode Lyapunov function (4) decreased on the way home
    assert m["min_pair_ever"] >= D_PHI
    _pngs_ok(tmp_path, m)


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
@pytest.mark.parametrize("config", ["fig6a_path_markers.json", "fig6b_obstacles.json"])
def test_fig6_reduced_keeps_clear_of_obstacles(tmp_path: Path, config: str) -> None:
    fig6 = _load("fig6_obstacles")
    m = fig6.run(config=PAPER / config, seed=2, out=tmp_path, progress=False,
                 overrides=dict(n_agents=60, duration=45.0, snapshot_times=[0.0, 45.0]))
    assert m["complete"] is True
    assert m["min_obstacle_ever"] >= D_PHI and m["obstacle_distance_ok"]
    assert m["min_pair_ever"] >= D_PHI and m["pair_distance_ok"]
    assert m["mean_distance_end"] < m["mean_distance_start"]
    _pngs_ok(tmp_path, m)


@pytest.mark.slow
@pytest.mark.ci_slow  # a long rollout: CI's slow subset (default suite budget)
def test_enter_ring_reduced_every_agent_reaches_O(tmp_path: Path) -> None:
    er = _load("enter_ring_500")
    m = er.run(seed=1, out=tmp_path, progress=False, overrides=dict(
        n_agents=20, spawn_r_min=10.0, spawn_r_max=20.0, duration=120.0,
        snapshot_times=[0.0, 120.0]))
    assert m["all_reached"] is True and m["reached_count"] == 20
    assert m["time_all_reached"] is not None and m["time_all_reached"] <= 120.0
    assert m["min_pair_ever"] >= D_PHI
    assert m["R_pack"] == pytest.approx(0.25 * np.sqrt(20 / (np.pi / (2 * np.sqrt(3)))))
    _pngs_ok(tmp_path, m)


def test_same_seed_same_run(tmp_path: Path) -> None:
    fig5 = _load("fig5_lyapunov")
    kw = dict(progress=False, make_figures=False, overrides=dict(n_agents=20, duration=5.0))
    fig5.run(seed=7, out=tmp_path / "a", **kw)
    fig5.run(seed=7, out=tmp_path / "b", **kw)
    fig5.run(seed=8, out=tmp_path / "c", **kw)
    a, b, c = (load_log(tmp_path / d)["poses"] for d in ("a/log", "b/log", "c/log"))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_ctrl_c_leaves_partial_log_and_metrics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                               ) -> None:
    fig4 = _load("fig4_stability")
    common = sys.modules["_common"]
    real_step = common.SwarmSim.step

    def step(self: Any) -> Any:
        if self.t >= 12.0:
            raise KeyboardInterrupt
        return real_step(self)

    monkeypatch.setattr(common.SwarmSim, "step", step)
    with pytest.raises(KeyboardInterrupt):
        fig4.run(seed=1, out=tmp_path, progress=False, overrides=dict(
            n_agents=40, spawn_r_min=15.0, spawn_r_max=30.0, respawn_r_min=32.0,
            respawn_r_max=40.0, duration=30.0, perturb_time=20.0, record_every=1,
            report_times=[10.0, 30.0], snapshot_times=[0.0, 10.0]))
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["complete"] is False and "KeyboardInterrupt" in m["reason"]
    assert m["fractions_at"]["10"]["converged"] is not None
    assert m["fractions_at"]["30"]["converged"] is None  # never reached
    lg = load_log(tmp_path / "log")
    assert lg.meta["completed"] is False
    assert lg.meta["steps"] == len(lg["t"]) == 240  # everything up to the interrupt
    assert (tmp_path / "fig4_stability.png").exists()  # figures of the partial run


def test_unknown_config_option_raises(tmp_path: Path) -> None:
    fig5 = _load("fig5_lyapunov")
    with pytest.raises(OptionError, match="n_agent"):
        fig5.run(out=tmp_path, overrides={"n_agent": 10}, progress=False)


def test_plotting_reads_logs_not_live_objects(tmp_path: Path) -> None:
    """plotting works from a log directory after the run, e.g. in another process."""
    fig5 = _load("fig5_lyapunov")
    fig5.run(seed=1, out=tmp_path, progress=False, make_figures=False,
             overrides=dict(n_agents=15, duration=4.0))
    from robotarium_agg.viz import plots as plotting

    fr = plotting.mode_fractions(tmp_path / "log")
    assert fr["t"].shape == (80,)
    fig = plotting.stability_figure(tmp_path / "log", snapshot_times=[0.0, 2.0])
    fig.savefig(tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 1000


# ----------------------------------------------------------------------------------------------
# Paper size (slow): the JSON configs as they are
# ----------------------------------------------------------------------------------------------


def test_fig4_numba_backend_is_the_same_run(tmp_path: Path) -> None:
    # --backend numba changes the speed only: the same log, step for step (where numba's C
    # library gives numpy's sin/cos/exp, as checked by numba_path.libm_agrees)
    pytest.importorskip("numba")
    from robotarium_agg.sim import numba_path
    if not numba_path.libm_agrees():
        pytest.skip("numba's sin/cos/exp differ from numpy's here: runs are compared in ulp")
    fig4 = _load("fig4_stability")
    kw = dict(seed=2, progress=False, make_figures=False, overrides=dict(
        n_agents=60, spawn_r_min=15.0, spawn_r_max=30.0, respawn_r_min=32.0,
        respawn_r_max=40.0, duration=30.0, perturb_time=20.0, report_times=[30.0],
        snapshot_times=[0.0, 30.0]))
    a = fig4.run(out=tmp_path / "numpy", **kw)
    b = fig4.run(out=tmp_path / "numba", backend="numba", **kw)
    la, lb = load_log(tmp_path / "numpy" / "log"), load_log(tmp_path / "numba" / "log")
    np.testing.assert_array_equal(la["poses"], lb["poses"])
    np.testing.assert_array_equal(la["mode"], lb["mode"])
    assert {k: v for k, v in a.items() if k != "run"} == {k: v for k, v in b.items()
                                                          if k != "run"}


@pytest.mark.ci_slow
@pytest.mark.slow
def test_fig4_full_size(tmp_path: Path) -> None:
    m = _load("fig4_stability").run(seed=1, out=tmp_path, progress=False)
    # our measured band over seeds 1-5 (docs/paper-results.md; rebuilt by
    # `python experiments/reproduce.py --full`, table fig4): 89.0-93.5 % at 140 s and
    # 82.8-90.6 % at 225 s (seed 1: 91.2 % and 83.8 %). The paper's ~85 % / ~84 % is a
    # documented comparison, not what this asserts.
    assert 0.89 <= m["fractions_at"]["140"]["converged"] <= 0.935
    assert 0.82 <= m["fractions_at"]["225"]["converged"] <= 0.91
    assert m["min_pair_ever"] >= D_PHI


@pytest.mark.ci_slow
@pytest.mark.slow
def test_fig5_full_size(tmp_path: Path) -> None:
    m = _load("fig5_lyapunov").run(seed=1, out=tmp_path, progress=False)
    assert set(m["chosen"]) == {"a", "b", "c"}


@pytest.mark.ci_slow
@pytest.mark.slow
@pytest.mark.parametrize("config", ["fig6a_path_markers.json", "fig6b_obstacles.json"])
def test_fig6_full_size(tmp_path: Path, config: str) -> None:
    m = _load("fig6_obstacles").run(config=PAPER / config, seed=1, out=tmp_path, progress=False)
    assert m["obstacle_distance_ok"] and m["pair_distance_ok"]


@pytest.mark.slow
def test_enter_ring_500_full_size(tmp_path: Path) -> None:
    """Paper: every one of 500 agents reaches O.  Our runs: it does not (see paper-results.md);
    this records the measured behaviour rather than the claim."""
    m = _load("enter_ring_500").run(seed=1, out=tmp_path, progress=False)
    assert m["min_pair_ever"] >= D_PHI
    # measured: 19 of 500 (seed 1) and 18 of 500 (seed 2) ever inside R_th in 900 s
    # (docs/paper-results.md); the paper's claim is all 500
    assert 10 <= m["reached_count"] <= 40


def test_animation_gif_from_log(tmp_path: Path) -> None:
    from robotarium_agg.viz.animation import frame_indices, main

    assert list(frame_indices(5, 10)) == [0, 1, 2, 3, 4]
    fi = frame_indices(1000, 7)
    assert len(fi) == 7 and fi[0] == 0 and fi[-1] == 999
    fig5 = _load("fig5_lyapunov")
    fig5.run(seed=1, out=tmp_path, progress=False, make_figures=False,
             overrides=dict(n_agents=10, duration=2.0))
    assert main([str(tmp_path / "log"), str(tmp_path / "a.gif"), "--max-frames", "6"]) == 0
    from PIL import Image

    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 6
    assert main([str(tmp_path / "log"), str(tmp_path / "a.avi")]) == 2  # unknown format
