"""Typed exceptions for robotarium-agg.

Every user-facing error names the argument, what was expected and what was given,
so that a caller can both read it and catch exactly what it can handle.
"""

from __future__ import annotations

__all__ = [
    "AggError",
    "BackendUnavailableError",
    "BarrierSolveError",
    "BarrierWarning",
    "ConfigError",
    "DriveInTimeoutError",
    "GainError",
    "LogError",
    "MeasurementError",
    "OptionError",
    "PreflightError",
    "RpsNotFoundError",
    "RpsVersionError",
    "SensorUnavailableError",
    "ShapeError",
    "ValueRangeError",
    "WorkerLostError",
]


class AggError(Exception):
    """Base class of every error raised by robotarium-agg."""


class ShapeError(AggError, ValueError):
    """An array argument has the wrong shape or dtype."""


class ValueRangeError(AggError, ValueError):
    """An argument is outside its allowed range (NaN, negative, too large, ...)."""


class MeasurementError(AggError, ValueError):
    """A :class:`~robotarium_agg.core.sensing.SignMeasurements` field is not a sign record.

    Attributes
    ----------
    field : str
        The offending field, e.g. ``"sgn_delta"``.
    expected : str
        What the field must be (dtype, shape or allowed values).
    got : str
        What was given.
    """

    def __init__(self, field: str, expected: str, got: str) -> None:
        super().__init__(f"{field}: expected {expected}, got {got}")
        self.field = field
        self.expected = expected
        self.got = got


class GainError(AggError, ValueError):
    """A gain set violates one of the paper's inequalities (3), (7), (8), (9) or the FoV bound.

    Attributes
    ----------
    equation : str
        The violated condition as :func:`~robotarium_agg.core.gains.check` names it, e.g. ``"8"`` or
        ``"FoV"``.
    required : float
        The bound the gain must exceed (or not exceed, for the FoV bound).
    given : float
        The value that was given.
    """

    def __init__(self, message: str, *, equation: str = "", required: float = float("nan"),
                 given: float = float("nan")) -> None:
        super().__init__(message)
        self.equation = equation
        self.required = required
        self.given = given


class OptionError(AggError, TypeError):
    """An unknown option name was given (we never silently ignore options, unlike rps v2)."""


class ConfigError(OptionError, ValueError):
    """A config file is missing, not valid JSON, or has an unknown key or a wrong-typed value.

    Attributes
    ----------
    file : str
        The config file (or ``"overrides"``).
    key : str
        The offending key (``""`` for a file-level problem).
    """

    def __init__(self, message: str, *, file: str = "", key: str = "") -> None:
        super().__init__(message)
        self.file = file
        self.key = key


class BackendUnavailableError(AggError, ImportError):
    """An optional compute back end was asked for but its package is not installed (e.g.
    ``SwarmSim(backend="numba")`` without numba: ``pip install 'robotarium-agg[fast]'``)."""


class RpsNotFoundError(AggError, ImportError):
    """The Robotarium Python simulator (``rps``) is not installed."""


class RpsVersionError(AggError, RuntimeError):
    """The installed ``rps`` matches neither known API (v1 PyPI 0.0.0 or v2 GitHub 2.x)."""


class SensorUnavailableError(AggError, RuntimeError):
    """A sensing mode needs a sensor the simulator does not provide (rps v1, or disabled)."""


class DriveInTimeoutError(AggError, RuntimeError):
    """rps v2's drive-in to the initial conditions did not finish within the step guard."""


class BarrierSolveError(AggError, RuntimeError):
    """A barrier-certificate QP failed and the chosen policy is to raise."""


class BarrierWarning(UserWarning):
    """A barrier-certificate QP was infeasible or inaccurate and a fallback policy was applied."""


class PreflightError(AggError, RuntimeError):
    """A submission bundle failed the preflight (see the JSON report for every reason)."""


class WorkerLostError(AggError, RuntimeError):
    """A process-pool worker ended without a result (killed by a signal, or out of memory); the
    rows finished before it are kept, and the same command resumes."""


class LogError(AggError, OSError):
    """A run log could not be written or read."""


def check_options(given: dict[str, object], allowed: set[str] | frozenset[str], *, where: str) -> None:
    """Raise :class:`OptionError` if ``given`` has keys outside ``allowed``, listing them."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise OptionError(
            f"{where}: unknown option(s) {unknown}; expected some of {sorted(allowed)}"
        )
