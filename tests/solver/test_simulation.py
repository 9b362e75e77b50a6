"""The solver as an object: Simulation with step(), run(), a start-state strategy and a
recorder; simulate() is the one-call convenience and gives the same numbers."""

import numpy as np
import pytest

import model
from model.errors import CFLError
from model.solver import PressureHistory, Simulation, StartState, simulate

SETTINGS = model.preset("reference", max_periods=6)


def test_run_is_simulate_bit_for_bit():
    sim = Simulation(settings=SETTINGS)
    history = PressureHistory()
    sol = sim.run(history)
    ref = simulate(settings=SETTINGS)
    for name in ("pressure_mmhg", "flow_ml_s", "area_cm2"):
        assert np.array_equal(getattr(sol, name), getattr(ref, name))
    assert sol.sse_history == ref.sse_history and sol.periods == ref.periods
    # the recorder saw every period run, the last one is the solution's
    assert history.periods == list(range(1, sol.periods + 1))
    assert np.array_equal(history.pressure_mmhg[-1], sol.pressure_mmhg[:, 0, 0])


def test_step_advances_the_state_and_reset_starts_again():
    sim = Simulation(settings=SETTINGS, start="rest")
    nt = sim.steps_per_period
    A0 = sim.state.A.copy()
    sim.step(nt // 2)
    sim.step(nt // 2)
    assert sim.n == nt and not np.array_equal(sim.state.A, A0)
    first = sim.recording.samples.copy()
    sim.reset()
    assert sim.n == 0 and np.array_equal(sim.state.A, A0)
    sim.run_period(0)
    assert np.array_equal(sim.recording.samples, first)  # one period in two steps = one step
    with pytest.raises(ValueError, match="blocks of 256"):
        sim.step(100)
    # steps across a period boundary: the samples are those of the period the run ends in
    sim.reset()
    sim.step(nt // 2)
    sim.step(nt)
    sim.step(nt // 2)
    two = sim.recording.samples.copy()
    sim.reset()
    sim.run_period(0)
    sim.run_period(1)
    assert sim.n == 2 * nt and np.array_equal(sim.recording.samples, two)


def test_start_state_strategies():
    starts = {kind: Simulation(settings=SETTINGS, start=kind).timings["initial_state"]
              for kind in ("rest", "steady", "periodic")}
    assert starts == {"rest": "rest", "steady": "steady", "periodic": "periodic"}
    sim = Simulation(settings=SETTINGS, start=StartState("steady"))
    assert not sim.linear_start
    assert np.all(sim.state.A > 0)


def test_a_failed_step_raises_with_its_context():
    sim = Simulation(settings=model.preset("reference", steps_per_period=1024))
    with pytest.raises(CFLError) as info:
        for _ in range(8):
            sim.step(256)
    assert info.value.step >= sim.n and info.value.period == 1
