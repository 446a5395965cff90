"""How many steps of latency the braking conditions survive: (9) and the tight law's two.

The collision-avoidance conditions assume an agent acts on what it senses now.  With ``k``
control steps of latency (it acts on the measurements of ``k`` steps ago, the robustness
study's ``latency`` fault), two agents closing head-on, each at speed ``v``, come
``2 v k dt`` closer than the condition allows for before either starts to react.  Adding that
distance to each condition's budget gives sufficient conditions under latency:

* (9), the paper's law (eq. 14: two agents meeting at ``d_c`` at ``v_bar`` both stop before
  ``d_phi``): ``v_bar^2 / lam + 2 v_bar k dt < d_c - d_phi``;
* the tight law's braking condition (:mod:`robotarium_agg.core.tight_law`, two agents meeting
  at ``d_c`` are both down to ``v_c`` before ``d_b``):
  ``(v_bar^2 - v_c^2) / lam + 2 v_bar k dt < d_c - d_b``;
* its creep condition (two creeping agents closing at ``2 v_c`` stop before ``d_phi``; the
  ``k = 0`` form already allows one step): ``2 v_c (k + 1) dt < d_b - d_phi``.

These are sufficient, not necessary: the worst case is a head-on meeting at full speed with
the delay at its worst phase, so a swarm can run collision-free beyond them (the study's
breaking points, docs/robustness.md).  They do say where no guarantee is left: at the paper's
simulation scale (Table I, ``dt`` = 0.05 s) neither law keeps one at a single step of latency.

Units: m, s, steps.  Pure functions; numpy not needed.
"""

from __future__ import annotations

from collections.abc import Callable

from .gains import Gains
from .tight_law import TightParams
from .validate import positive, positive_int

__all__ = ["MARGIN_TOL", "latency_steps_paper", "latency_steps_tight", "paper_margin", "tight_margins"]


def _check(gains: object) -> Gains:
    if not isinstance(gains, Gains):
        from .errors import OptionError
        raise OptionError(f"gains: expected a Gains, got {type(gains).__name__}")
    return gains


def paper_margin(gains: Gains, dt: float, k: int) -> float:
    """``d_c - d_phi - v_bar^2 / lam - 2 v_bar k dt`` [m]: (9) holds under ``k`` steps of
    latency iff this is > 0 (module docstring; :data:`MARGIN_TOL`)."""
    g = _check(gains)
    dt = positive(dt, "dt")
    k = positive_int(k, "k", minimum=0)
    v = g.v_bar_eff
    return g.d_c - g.d_phi - v * v / g.lam - 2.0 * v * k * dt


def tight_margins(params: TightParams, gains: Gains, dt: float, k: int) -> tuple[float, float]:
    """The tight law's two margins [m] under ``k`` steps of latency, ``(braking, creep)``:
    ``d_c - d_b - (v_bar^2 - v_c^2) / lam - 2 v_bar k dt`` and
    ``d_b - d_phi - 2 v_c (k + 1) dt``; both must be > 0 (module docstring)."""
    g = _check(gains)
    if not isinstance(params, TightParams):
        from .errors import OptionError
        raise OptionError(f"params: expected a TightParams, got {type(params).__name__}")
    dt = positive(dt, "dt")
    k = positive_int(k, "k", minimum=0)
    v, vc, db = g.v_bar_eff, params.creep_speed, params.near_range
    lam = g.lam if params.brake_rate is None else params.brake_rate
    braking = g.d_c - db - (v * v - vc * vc) / lam - 2.0 * v * k * dt
    creep = db - g.d_phi - 2.0 * vc * (k + 1) * dt
    return braking, creep


#: A margin must exceed this [m] to count as positive: a condition met with equality in exact
#: arithmetic (e.g. 0.23 - 0.21 = 2 * 0.1 * 3 * (1/30) m) can round either way.
MARGIN_TOL = 1e-12


def _largest(margin_at: Callable[[int], float], bound: int) -> int:
    # the margins decrease in k: the last k >= 0 with a positive margin, -1 if none
    k = -1
    while k + 1 <= bound and margin_at(k + 1) > MARGIN_TOL:
        k += 1
    return k


def latency_steps_paper(gains: Gains, dt: float, *, at_most: int = 10_000) -> int:
    """The largest ``k`` for which (9) holds under ``k`` steps of latency at step ``dt`` [s];
    ``-1`` if it fails without latency.  (``at_most`` bounds the search.)"""
    return _largest(lambda k: paper_margin(gains, dt, k), at_most)


def latency_steps_tight(params: TightParams, gains: Gains, dt: float, *,
                        at_most: int = 10_000) -> int:
    """The largest ``k`` for which both tight-law conditions hold under ``k`` steps of latency
    at step ``dt`` [s]; ``-1`` if they fail without latency."""
    return _largest(lambda k: min(tight_margins(params, gains, dt, k)), at_most)
