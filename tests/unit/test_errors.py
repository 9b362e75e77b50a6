"""Typed solver failures: attributes, pickling, and the ensemble's retry policy on types."""

import pickle

import pytest

import model
from model import errors
from model.errors import (
    CFLError,
    MatchingNewtonError,
    NoPeriodicConvergenceError,
    SimulationError,
    StepError,
    from_kernel_code,
)


def test_kernel_codes_map_to_the_step_error_subclasses():
    classes = {code: type(from_kernel_code(code, "x")) for code in errors.ERROR_CAUSES}
    assert classes == {errors.ERR_CFL: CFLError, errors.ERR_JUNCTION: errors.JunctionNewtonError,
                       errors.ERR_MATCHING: MatchingNewtonError,
                       errors.ERR_NAN: errors.NonFiniteStateError}
    assert all(issubclass(c, StepError) for c in classes.values())
    assert not issubclass(NoPeriodicConvergenceError, StepError)
    with pytest.raises(ValueError, match="unknown kernel error code"):
        from_kernel_code(errors.ERR_NONE, "x")


def test_attributes_survive_pickling_and_a_new_message():
    exc = NoPeriodicConvergenceError("no periodic convergence", vessel="MPA", time_s=2.0,
                                     period=2, step=16384, sse_history=(3.0, 1.0))
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is NoPeriodicConvergenceError and str(back) == str(exc)
    assert (back.vessel, back.time_s, back.period, back.step, back.sse_history) == \
        ("MPA", 2.0, 2, 16384, (3.0, 1.0))
    other = exc.with_message("again")
    assert type(other) is NoPeriodicConvergenceError and str(other) == "again"
    assert other.sse_history == (3.0, 1.0) and other.period == 2
    assert SimulationError("only a message").vessel is None  # callers may omit the context


def test_public_names():
    assert model.SimulationError is SimulationError and model.CFLError is CFLError
    from model import solver  # noqa: F401  (the old import path keeps working)

    assert solver.SimulationError is SimulationError


def _fake_simulate(raise_):
    calls = []

    def simulate(values, *, settings, **kwargs):
        calls.append(settings)
        raise raise_(len(calls))

    return simulate, calls


def test_retry_dispatches_on_the_type_not_the_text(monkeypatch):
    import model.solver
    from model.uq.ensemble import CFL_RETRIES, SLOW_CONVERGENCE_PERIODS, model_evaluate

    settings = model.preset("reference", max_periods=10)
    # a CFL failure whatever its message: retried with halved time steps, then re-raised
    # with its type and attributes, the retries named in the message
    fake, calls = _fake_simulate(lambda n: CFLError(f"boom {n}", vessel="LIV", period=n))
    monkeypatch.setattr(model.solver, "simulate", fake)
    with pytest.raises(CFLError, match=r"boom 3 \(after retries") as info:
        model_evaluate({}, settings=settings)
    assert info.value.vessel == "LIV" and info.value.period == 3
    assert [s.steps_per_period for s in calls] == [settings.steps_per_period * 2**i
                                                   for i in range(CFL_RETRIES + 1)]
    # the CFL message on a base-class error is not a CFL failure: no retry
    fake, calls = _fake_simulate(lambda n: SimulationError("CFL condition violated"))
    monkeypatch.setattr(model.solver, "simulate", fake)
    with pytest.raises(SimulationError):
        model_evaluate({}, settings=settings)
    assert len(calls) == 1
    # no periodic convergence: once more with more periods
    fake, calls = _fake_simulate(lambda n: NoPeriodicConvergenceError("slow", period=n))
    monkeypatch.setattr(model.solver, "simulate", fake)
    with pytest.raises(NoPeriodicConvergenceError, match="after retries"):
        model_evaluate({}, settings=settings)
    assert [s.max_periods for s in calls] == [10, SLOW_CONVERGENCE_PERIODS]
    # a Newton failure is the model's, not the time step's: no retry
    fake, calls = _fake_simulate(lambda n: MatchingNewtonError("no root"))
    monkeypatch.setattr(model.solver, "simulate", fake)
    with pytest.raises(MatchingNewtonError, match="^no root$"):
        model_evaluate({}, settings=settings)
    assert len(calls) == 1
