"""Typed failures of the solver.

Every failure of a run raises a :class:`SimulationError` subclass, so a caller dispatches on
the type (``except CFLError``), never on the message text. Each carries where and when it
happened as attributes; the message says the same in words.

=============================== ==================================================
class                           cause
=============================== ==================================================
:class:`CFLError`               time step larger than h/(|u|+c) in some vessel
:class:`JunctionNewtonError`    the Newton solve of a bifurcation did not converge
:class:`MatchingNewtonError`    the Newton solve of a tree outlet did not converge
:class:`NonFiniteStateError`    non-finite or non-positive area, or non-finite flow
:class:`NoPeriodicConvergenceError` ``max_periods`` periods without a periodic state
=============================== ==================================================

The first four are raised by the time-stepping kernels (:mod:`model.kernels` returns an error
code, :func:`from_kernel_code` turns it into the exception); they derive from
:class:`StepError`.

Examples
--------
>>> exc = CFLError("CFL condition violated in vessel MPA", vessel="MPA", time_s=0.1,
...                period=1, step=963)
>>> isinstance(exc, SimulationError), exc.vessel, exc.period
(True, 'MPA', 1)
>>> import pickle
>>> pickle.loads(pickle.dumps(exc)).step
963
"""

from __future__ import annotations

#: Error codes the kernels write into ``err[0]`` (0: no failure).
ERR_NONE, ERR_CFL, ERR_JUNCTION, ERR_MATCHING, ERR_NAN = 0, 1, 2, 3, 4
#: The cause of each code in words (the start of the exception's message).
ERROR_CAUSES = {
    ERR_CFL: "CFL condition violated (time step larger than h/(|u|+c))",
    ERR_JUNCTION: "junction Newton solve did not converge",
    ERR_MATCHING: "structured-tree matching Newton solve did not converge",
    ERR_NAN: "non-finite or non-positive area, or non-finite flow",
}

__all__ = [
    "SimulationError", "StepError", "CFLError", "JunctionNewtonError", "MatchingNewtonError",
    "NonFiniteStateError", "NoPeriodicConvergenceError", "from_kernel_code",
]


class SimulationError(RuntimeError):
    """The solver failed: CFL violation, Newton failure, non-finite state or no periodic
    convergence. The message names the vessel, the time and the cause.

    Parameters
    ----------
    message : str
        What happened, in words.
    vessel : str, optional
        Name of the vessel where the failure was detected.
    time_s : float, optional
        Simulated time of the failure. [s]
    period : int, optional
        Cardiac period of the failure (1 = the first).
    step : int, optional
        Time step of the failure, counted from the start of the run.
    """

    def __init__(self, message: str = "", *, vessel: str | None = None,
                 time_s: float | None = None, period: int | None = None,
                 step: int | None = None) -> None:
        super().__init__(message)
        self.vessel = vessel
        self.time_s = time_s
        self.period = period
        self.step = step

    def context(self) -> dict:
        """The attributes (vessel, time_s, period, step) as keyword arguments."""
        return {"vessel": self.vessel, "time_s": self.time_s, "period": self.period,
                "step": self.step}

    def with_message(self, message: str) -> SimulationError:
        """A copy of the same type and attributes with another message."""
        return _rebuild(type(self), message, dict(self.__dict__))

    def __reduce__(self):  # keep the attributes across processes (dask workers)
        return (_rebuild, (type(self), str(self), self.__dict__))


def _rebuild(cls, message, state):
    exc = cls.__new__(cls)
    SimulationError.__init__(exc, message)
    exc.__dict__.update(state)
    return exc


class StepError(SimulationError):
    """A time step failed inside the kernels (the state is not advanced past it)."""

    #: The kernel error code (:mod:`model.kernels`) of this failure.
    code: int = -1


class CFLError(StepError):
    """The CFL condition is violated: time step larger than h/(|u|+c)."""

    code = ERR_CFL


class JunctionNewtonError(StepError):
    """The Newton solve of a bifurcation's six conditions did not converge."""

    code = ERR_JUNCTION


class MatchingNewtonError(StepError):
    """The Newton solve coupling a terminal artery/vein pair to its tree did not converge."""

    code = ERR_MATCHING


class NonFiniteStateError(StepError):
    """Non-finite or non-positive area, or non-finite flow."""

    code = ERR_NAN


class NoPeriodicConvergenceError(SimulationError):
    """The MPA inlet pressure did not become periodic within ``max_periods`` periods.

    ``period`` is the number of periods run; ``sse_history`` holds the sums of squared
    period-to-period changes of the MPA inlet pressure. [mmHg^2]
    """

    def __init__(self, message: str = "", *, sse_history: tuple[float, ...] = (),
                 **context) -> None:
        super().__init__(message, **context)
        self.sse_history = tuple(sse_history)


_BY_CODE = {cls.code: cls for cls in (CFLError, JunctionNewtonError, MatchingNewtonError,
                                      NonFiniteStateError)}


def from_kernel_code(code: int, message: str, **context) -> StepError:
    """The :class:`StepError` subclass of a kernel error code, built with ``message``.

    >>> type(from_kernel_code(3, "no root")).__name__
    'MatchingNewtonError'
    """
    try:
        cls = _BY_CODE[int(code)]
    except KeyError:
        raise ValueError(f"unknown kernel error code {code}") from None
    return cls(message, **context)
