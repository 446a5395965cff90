"""Generate the one-file Robotarium submission of a scenario: ``experiment.py``.

    robotarium-agg submit ring --out hardware/ring             (writes, preflights, prints the form)

The file is what a Robotarium user writes by hand: the experiment as literals at the top
(``N``, ``INITIAL_POSES``, ``DURATION``, ``ESTIMATED_DURATION``, the gains, the obstacle
edges), then the package's own functions, copied from its source by
:func:`~robotarium_agg.testbed.extract.extract` (never by hand: a change in ``core/`` shows up in
a regenerated file, and ``tests/test_submissions.py`` keeps the committed files identical to
what :func:`render` writes now), then ``main()`` with the loop
``get_poses -> signs -> controller -> set_velocities -> step`` and ``debug()`` at the end.
It imports only numpy, matplotlib (the live figure), the standard library and ``rps``.

The controller is a parameter: :data:`METHODS` maps a method name to a
:class:`SubmissionMethod` (the package functions it needs, its set-up and its per-step lines).
``signs`` is the paper's sign-only law; ``barrier`` is the baseline of ref. [37], a
straight-line nominal under a barrier certificate; ``tight`` is our tight sign-only law
(:mod:`robotarium_agg.core.tight_law` with ``TIGHT_GTERNAL``). Adding a law is one more entry.

On the testbed the file runs v2's drive-in, the controller for ``DURATION`` s, saves its log
every ``LOG_EVERY`` steps (about 3 s) as ``agg_chunk_*.npz`` + ``agg_meta.json`` in the working
directory (the returned data files; a run cut short keeps everything up to its last chunk),
prints one ``AGG-SUMMARY`` line and calls ``debug()``. ``ROBOTARIUM_AGG_HEADLESS=1`` (local
checks only: no figure, no real-time wait) and ``ROBOTARIUM_AGG_DURATION`` (shorter controller
time [s]) are read from the environment; on the testbed neither is set.
"""

from __future__ import annotations

import hashlib
import json
import re
import string
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import OptionError, ValueRangeError
from ..core.gains import PRESETS, Gains, preset
from ..core.obstacles import ObstacleSet, arena_walls
from ..robotarium.experiment import drive_in_budget, estimated_duration, obstacle_records
from ..robotarium.platform import ARENA, GTERNAL, TESTBED
from ..robotarium.scenarios import SCENARIOS, Scenario, check_reachable, make_scenario
from .extract import Extracted, extract

__all__ = ["GAIN_PRESETS", "METHODS", "SubmissionMethod", "SubmitOptions", "build_scenario",
           "render"]

#: Gain presets ``--gains`` accepts: ``scenario`` (the scenario's own) or a preset of
#: :mod:`robotarium_agg.core.gains`.
GAIN_PRESETS = ("scenario", *PRESETS)
MAX_ROBOTS, MAX_DURATION, TIME_STEP = TESTBED.max_robots, TESTBED.max_duration, TESTBED.time_step
#: Steps between two writes of the log (about 3 s at 0.033 s per step).
LOG_EVERY = 90


@dataclass(frozen=True)
class SubmissionMethod:
    """One controller a submission can run.

    Attributes
    ----------
    title : str
        One line for the file's docstring.
    wanted : tuple of (module, name)
        Package definitions the lines below use (copied with what they need).
    setup : str
        Lines of ``main()`` before the loop (indented 4 spaces), after ``x0``.
    control : str
        Lines of the loop (indented 8 spaces) that turn the poses ``x`` into the commands
        ``dxu`` (2, N) and the robots' ``mode`` (N,); ``record`` (a dict) adds log fields.
    imports : tuple of str
        Import statements of the testbed's software the lines need (e.g. an rps barrier).
    params : callable, optional
        ``params() -> {name: literal}``: values substituted for ``$name`` in ``setup`` (the
        law's own parameters, read from the package when the file is written).
    """

    title: str
    wanted: tuple[tuple[str, str], ...]
    setup: str
    control: str
    imports: tuple[str, ...] = ()
    params: Callable[[], dict[str, str]] | None = None

    def setup_text(self) -> str:
        """``setup`` with ``params()`` substituted."""
        if self.params is None:
            return self.setup
        return string.Template(self.setup).substitute(self.params())


_COMMON = (("robotarium.commands", "scale_to_wheels"), ("io.runlog", "RunLog"),
           ("robotarium.figure", "LiveFigure"), ("core.controller", "FREE"))

#: The tight law's parameters on the testbed (what ``robotarium-agg run --method ours`` uses).
TIGHT_PARAMS_NAME = "TIGHT_GTERNAL"


def _tight_params() -> dict[str, str]:
    from ..core import tight_law
    p: tight_law.TightParams = getattr(tight_law, TIGHT_PARAMS_NAME)
    if p.exit_turn_steps:
        # the submission carries tight_law() only, not the exit turn's memory
        raise NotImplementedError(f"{TIGHT_PARAMS_NAME}: the exit turn (exit_turn_steps = "
                                  f"{p.exit_turn_steps}) is not in the submission template")
    return {"params_name": TIGHT_PARAMS_NAME, "near_range": repr(p.near_range),
            "near_half_angle": repr(p.near_half_angle), "creep_speed": repr(p.creep_speed),
            "ring_cap": repr(bool(p.ring_cap)), "ring_hold": repr(bool(p.ring_hold)),
            "lam": 'g["lam"]' if p.brake_rate is None else f"np.full(N, {p.brake_rate!r})"}


METHODS: dict[str, SubmissionMethod] = {
    "signs": SubmissionMethod(
        title="Sign-only swarm aggregation (Shah & Vachhani, RA-L 2019, section III).",
        wanted=(("core.sensing", "edge_signs"), ("core.controller", "switched_law"), *_COMMON),
        setup='''\
    g = {name: np.full(N, value) for name, value in GAINS.items()}
    law = [g[name] for name in ("v_max", "kappa", "beta", "k", "lam", "recovery_rate")]
    mode = np.full(N, FREE, dtype=np.int8)
    t_switch, v_switch, v = np.zeros(N), g["v_max"].copy(), g["v_max"].copy()
''',
        control='''\
        signs = edge_signs(x, g["d_c"], g["delta_c"], g["R_th"], TARGET, *EDGES, len(OBSTACLES) + 4)
        mode, t_switch, v_switch, v, u = switched_law(mode, t_switch, v_switch, v, *signs, t,
                                                      *law, ENTER_RING)
        dxu = np.stack(scale_to_wheels(v, u, *WHEELS))
        record = dict(sgn_theta_dot=signs[0], in_fov=signs[1], sgn_delta=signs[2],
                      inside_target=signs[3], nominal=np.stack([v, u]))
'''),
    "barrier": SubmissionMethod(
        title="Baseline of Shah & Vachhani (RA-L 2019, ref. [37]): straight-line nominal under\n"
              "the testbed's barrier-certificate QP (rps v2's, solved exactly with numpy).",
        wanted=(("core.nominal", "straight_line_velocity"),
                ("baselines.barrier.unicycle", "projected_points"),
                ("baselines.barrier.unicycle", "uni_to_si_velocities"),
                ("baselines.barrier.unicycle", "si_to_uni_velocities"),
                ("baselines.barrier.dual_newton", "DenseBarrier"), *_COMMON),
        setup='''\
    # BarrierRunner's QP (robotarium_agg/robotarium/barrier_method.py): rps v2's
    # create_si_barrier_certificate_with_boundary with radius 0.18 m between points 0.03 m
    # ahead, gain 150, octagon inradius v_max, the arena; solved exactly (DenseBarrier)
    d, v_max = 0.03, GAINS["v_max"]
    barrier = DenseBarrier(safety_radius=0.18, barrier_gain=150.0,
                           magnitude_limit=v_max / math.cos(math.pi / 8),
                           boundary=(-1.6, 1.6, -1.0, 1.0))
    limits = (*WHEELS[:3], min(v_max, WHEELS[3]))
    mode = np.full(N, FREE, dtype=np.int8)
''',
        control='''\
        points = projected_points(x, d)
        nominal = si_to_uni_velocities(straight_line_velocity(points, TARGET, v_max=v_max), x, d)
        wanted = np.stack(scale_to_wheels(nominal[0], nominal[1], *limits))
        safe = si_to_uni_velocities(barrier(uni_to_si_velocities(wanted, x, d), points), x, d)
        dxu = np.stack(scale_to_wheels(safe[0], safe[1], *limits))
        record = dict(nominal=nominal, barrier_kkt=barrier.kkt, barrier_failed=barrier.failed)
'''),
    "tight": SubmissionMethod(
        title="The tight sign-only law (ours; robotarium_agg/core/tight_law.py):\n"
              "the paper's measurements plus a near cone (d_b, pi/2); brake to a creep, stop at\n"
              "d_b; inside R_th robots creep at v_c, and one blocked there holds its heading\n"
              "(ring hold) until its near cone clears (ENTER_RING is not used).",
        wanted=(("core.sensing", "edge_signs"), ("core.tight_law", "tight_law"), *_COMMON),
        params=_tight_params,
        setup='''\
    g = {name: np.full(N, value) for name, value in GAINS.items()}
    # the law's own parameters: $params_name of robotarium_agg/core/tight_law.py
    near_range, near_half_angle = np.full(N, $near_range), np.full(N, $near_half_angle)
    creep_speed, ring_cap, ring_hold = $creep_speed, $ring_cap, $ring_hold
    law = [g["v_max"], g["kappa"], g["beta"], g["k"], $lam, g["recovery_rate"]]
    tight_mode = np.full(N, FREE, dtype=np.int8)
    t_switch, v_switch, v = np.zeros(N), g["v_max"].copy(), g["v_max"].copy()
''',
        control='''\
        signs = edge_signs(x, g["d_c"], g["delta_c"], g["R_th"], TARGET, *EDGES, len(OBSTACLES) + 4)
        near = edge_signs(x, near_range, near_half_angle, g["R_th"], TARGET, *EDGES,
                          len(OBSTACLES) + 4)
        tight_mode, t_switch, v_switch, v, u = tight_law(
            tight_mode, t_switch, v_switch, v, signs[0], signs[1], signs[3], near[1], near[2], t,
            *law, creep_speed, ring_cap, ring_hold)
        # shown and logged as the paper's modes (CAUTION homes like FREE; BLOCKED = ENGAGED)
        mode = np.where(tight_mode == CAUTION, FREE, tight_mode).astype(np.int8)
        dxu = np.stack(scale_to_wheels(v, u, *WHEELS))
        record = dict(sgn_theta_dot=signs[0], in_fov=signs[1], sgn_delta=signs[2],
                      inside_target=signs[3], near_in_fov=near[1], near_sgn_delta=near[2],
                      tight_mode=tight_mode, nominal=np.stack([v, u]))
'''),
}


_TEMPLATE = string.Template('''\
"""Robotarium submission: $scenario_name, $method_name ($n robots, $duration s after the drive-in).

$title
$description

Generated by robotarium-agg $version (`$command`): regenerate, do not edit.
The functions below are copied from the package's own source:
$origins

Upload this file alone and tick it as "main". Form: number of robots N = $n, estimated
duration ESTIMATED_DURATION = $estimated s (DURATION plus $drive_in s for the drive-in).
Returned data: agg_meta.json and agg_chunk_*.npz, written every LOG_EVERY steps
(`robotarium-agg returned DIR` gives metrics, plots and an animation). Local checks only:
ROBOTARIUM_AGG_HEADLESS=1 (no figure, no real-time wait), ROBOTARIUM_AGG_DURATION=seconds.
"""

$imports

SCENARIO, METHOD, SEED = $scenario, $method, $seed
N = $n
DURATION = $duration  # controller time after the drive-in [s]
ESTIMATED_DURATION = $estimated  # for the form: DURATION + drive-in budget [s]
TIME_STEP = $time_step  # [s]
TARGET = np.array($target)  # O [m]
INITIAL_POSES = np.array($poses)  # x [m], y [m], heading [rad]
GAINS = $gains
ENTER_RING = $enter_ring  # False: a robot stops inside R_th (the paper's category 1)
OBSTACLES = $obstacles
# virtual-agent edges of OBSTACLES, then the 4 walls: starts, ends (S, 2) [m], obstacle index
EDGES = (np.array($edge_a),
         np.array($edge_b),
         np.array($edge_owner))
WHEELS = $wheels  # wheel radius [m], base length [m], wheel limit [rad/s], speed limit [m/s]
LOG_EVERY = $log_every  # steps between two writes of the data files (~3 s)
SHOW_FOV = $show_fov  # draw each robot's field-of-view cone


$source

def main():
    headless = os.environ.get("ROBOTARIUM_AGG_HEADLESS") == "1"
    duration = float(os.environ.get("ROBOTARIUM_AGG_DURATION", DURATION))
    r = robotarium.Robotarium(number_of_robots=N, show_figure=not headless,
                              sim_in_real_time=not headless,
                              initial_conditions=INITIAL_POSES.copy())
    live = None
    if not headless:
        live = LiveFigure(r._axes_handle, N, TARGET, GAINS["R_th"], OBSTACLES, GAINS["d_c"],
                          GAINS["delta_c"], SHOW_FOV)
    meta = dict(scenario=SCENARIO, method=METHOD, seed=SEED, n=N, target=TARGET.tolist(),
                R_th=GAINS["R_th"], gains=GAINS, enter_ring=ENTER_RING, duration=duration,
                obstacles=OBSTACLES, initial_poses=INITIAL_POSES.tolist())
    log = RunLog(".", meta=meta, chunk_steps=LOG_EVERY, prefix="agg_")
$setup
    steps = max(1, round(duration / TIME_STEP))
    for k in range(steps):
        t = k * TIME_STEP
        x = r.get_poses()
        t0 = time.perf_counter()
$control
        record["control_seconds"] = time.perf_counter() - t0
        r.set_velocities(np.arange(N), dxu)
        r.step()
        log.append(t=t, poses=x, mode=mode, saturated=dxu, sent=dxu, **record)
        if live is not None:
            live.update(x, mode)
    log.close(completed=True, summary=dict(steps=steps))
    print("AGG-SUMMARY " + json.dumps(dict(scenario=SCENARIO, method=METHOD, n=N, steps=steps,
                                           modes=np.bincount(mode, minlength=3).tolist())))
    r.debug()


if __name__ == "__main__":
    main()
''')


@dataclass(frozen=True)
class SubmitOptions:
    """What ``robotarium-agg submit`` was asked for (recorded in ``submission.json``)."""

    scenario: str
    n: int | None = None
    seed: int = 0
    duration: float | None = None
    method: str = "signs"
    gains: str = "scenario"
    enter_ring: bool = False
    headings: str = "aim"
    fov: bool = False

    def as_dict(self) -> dict[str, Any]:
        return dict(vars(self))

    def command(self) -> str:
        """The command line that writes this file."""
        parts = ["robotarium-agg submit", self.scenario]
        if self.n is not None:
            parts.append(f"--n {self.n}")
        if self.seed:
            parts.append(f"--seed {self.seed}")
        if self.duration is not None:
            parts.append(f"--duration {self.duration:g}")
        if self.method != "signs":
            parts.append(f"--method {self.method}")
        if self.gains != "scenario":
            parts.append(f"--gains {self.gains}")
        if self.enter_ring:
            parts.append("--enter-ring")
        if self.headings != "aim":
            parts.append("--random-headings")
        if self.fov:
            parts.append("--fov")
        return " ".join(parts)


def build_scenario(o: SubmitOptions) -> Scenario:
    """The scenario of ``o``, checked: at most 20 robots, reachable ICs, within 900 s.

    Raises
    ------
    OptionError
        Unknown scenario, method or gain preset.
    ValueRangeError
        Unreachable initial conditions or too long a run.
    """
    if o.scenario not in SCENARIOS:
        raise OptionError(f"scenario: expected one of {sorted(SCENARIOS)}, got {o.scenario!r}")
    if o.method not in METHODS:
        raise OptionError(f"method: expected one of {sorted(METHODS)}, got {o.method!r}")
    if o.gains not in GAIN_PRESETS:
        raise OptionError(f"gains: expected one of {list(GAIN_PRESETS)}, got {o.gains!r}")
    kw: dict[str, Any] = {"seed": o.seed, "enter_ring": o.enter_ring, "headings": o.headings}
    if o.n is not None:
        if not 1 <= o.n <= MAX_ROBOTS:
            raise ValueRangeError(f"n: expected 1..{MAX_ROBOTS} robots, got {o.n}")
        kw["n"] = o.n
    if o.duration is not None:
        kw["duration"] = float(o.duration)
    if o.gains != "scenario":
        kw["gains"] = preset(o.gains)
    sc = make_scenario(o.scenario, **kw)
    reasons = check_reachable(sc.initial_poses)
    if reasons:
        raise ValueRangeError(f"scenario {o.scenario}: initial conditions not reachable: "
                              f"{reasons}")
    if not (np.isfinite(sc.duration) and sc.duration > 0):
        raise ValueRangeError(f"duration: expected a positive number of seconds, got "
                              f"{sc.duration}")
    budget = drive_in_budget(sc.name)
    if sc.duration + budget > MAX_DURATION:
        raise ValueRangeError(f"duration: expected controller time + drive-in budget "
                              f"{budget:g} s <= {MAX_DURATION:g} s, got "
                              f"{sc.duration:g} + {budget:g} s")
    return sc


def _rows(a: Any, digits: int = 6) -> str:
    """A nested list literal with rounded floats, one row per line for 2-D input."""
    arr = np.asarray(a, dtype=float)
    r = np.round(arr, digits) + 0.0  # + 0.0: no "-0.0"
    if arr.ndim == 1:
        return repr(r.tolist())
    inner = ",\n    ".join(repr(row) for row in r.tolist())
    return "[\n    " + inner + "]"


def _flat(a: Any) -> str:
    """A 2-D list literal on one line, rounded to 6 digits."""
    return repr((np.round(np.asarray(a, dtype=float), 6) + 0.0).tolist())


def _gains_literal(g: Gains) -> str:
    d = {k: v for k, v in g.as_dict().items() if k in ("v_max", "kappa", "beta", "k", "lam", "d_c",
                                                  "delta_c", "R_th", "recovery_rate")}
    return "{\n    " + ",\n    ".join(f"{k!r}: {v!r}" for k, v in d.items()) + "}"


def _extracted(method: SubmissionMethod) -> Extracted:
    code = _TEMPLATE.template + method.setup + method.control
    attrs = " ".join(sorted(set(re.findall(r"\.([A-Za-z_]\w*)", code))))
    return extract(method.wanted, template_code="\n".join(f"_.{a}" for a in attrs.split()))


def render(o: SubmitOptions) -> tuple[str, Scenario]:
    """The text of ``experiment.py`` for ``o`` and its scenario."""
    from .. import __version__

    sc = build_scenario(o)
    m = METHODS[o.method]
    if o.method == "tight":
        from ..core import tight_law
        # the braking conditions of the law on these gains and the testbed's step (GainError)
        getattr(tight_law, TIGHT_PARAMS_NAME).check(sc.gains, TIME_STEP)
    ex = _extracted(m)
    imports = sorted(set(ex.imports) | {"import json", "import math", "import os",
                                         "import time", "import numpy as np"},
                     key=lambda i: (i.startswith("from "), i.split()[1]))
    std = [i for i in imports if i.split()[1].split(".")[0] not in ("numpy", "matplotlib")]
    third = [i for i in imports if i not in std]
    import_block = "\n".join([*std, "", *third, "import rps.robotarium as robotarium",
                              *m.imports])
    origins = "\n".join(f"  robotarium_agg/{mod.replace('.', '/')}.py: {', '.join(names)}"
                        for mod, names in ex.origins.items())
    obs = sc.obstacles
    world = ObstacleSet(tuple(obs) + arena_walls(*ARENA))
    ea, eb, eo = world.edge_arrays()
    estimated = round(estimated_duration(sc), 1)
    p = GTERNAL
    text = _TEMPLATE.substitute(
        scenario_name=sc.name, method_name=o.method, n=sc.n, duration=repr(float(sc.duration)),
        title=m.title, description=sc.description, version=__version__, command=o.command(),
        origins=origins, estimated=repr(estimated), drive_in=f"{drive_in_budget(sc.name):g}",
        imports=import_block, scenario=repr(sc.name), method=repr(o.method), seed=repr(o.seed),
        time_step=repr(TIME_STEP), target=repr([float(v) for v in sc.target]),
        poses=_rows(sc.initial_poses), gains=_gains_literal(sc.gains),
        enter_ring=repr(bool(sc.enter_ring)), obstacles=_obstacles_literal(obs),
        edge_a=_flat(ea), edge_b=_flat(eb), edge_owner=repr(eo.tolist()),
        wheels=repr((p.wheel_radius, p.base_length, p.max_wheel_speed, p.max_linear_speed)),
        log_every=LOG_EVERY, show_fov=repr(bool(o.fov)), source=ex.source.rstrip() + "\n",
        setup=m.setup_text().rstrip("\n"), control=m.control.rstrip("\n"))
    return text, sc


def _obstacles_literal(obs: ObstacleSet) -> str:
    recs = obstacle_records(obs)
    if not recs:
        return "[]"
    for r in recs:
        if "points" in r:
            r["points"] = [[round(float(c), 6) for c in pt] for pt in r["points"]]
    return "[\n    " + ",\n    ".join(repr(r) for r in recs) + "]"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def form(sc: Scenario, o: SubmitOptions) -> dict[str, Any]:
    """What the testbed's upload form asks for."""
    return {"number_of_robots": sc.n,
            "estimated_duration_seconds": round(estimated_duration(sc), 1),
            "controller_seconds": float(sc.duration),
            "drive_in_budget_seconds": drive_in_budget(sc.name),
            "files_to_upload": ["experiment.py"], "main_file": "experiment.py"}


def manifest_text(sc: Scenario, o: SubmitOptions, files: dict[str, str]) -> str:
    from .. import __version__
    return json.dumps({"written_by": "robotarium-agg submit", "version": __version__,
                       "command": o.command(), "options": o.as_dict(), "form": form(sc, o),
                       "files": files}, indent=2) + "\n"
