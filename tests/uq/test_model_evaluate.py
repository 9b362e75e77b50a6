"""The real-model evaluate of the ensembles: a CFL violation is retried with a finer time step.

The point below is a prior sample (reference preset) whose 8192-step run violates the CFL
condition in the left inferior vein during the second period; halving the time step keeps the
scheme and the grid and gives a converged solution, recorded in the sample's notes.
"""

import numpy as np
import pytest

from model.errors import CFLError, NoPeriodicConvergenceError
from model.settings import resolve
from model.solver import simulate
from model.uq.ensemble import CFL_MESSAGE, model_evaluate

POINT = {"K_A": 947821.6430544853, "K_ST": 303860.5862297118, "K_V": 1087737.8393057734,
         "alpha": 0.8419838398694992, "beta": 0.683832327928394, "lrr_A": 17.177274003624916,
         "lrr_V": 13.406008630990982, "r_min": 0.00946301573701203}


def test_cfl_violation_is_retried_with_half_the_time_step():
    settings = resolve("reference")
    with pytest.raises(CFLError, match=CFL_MESSAGE):
        simulate(POINT, settings=settings)
    record = model_evaluate(POINT, settings=settings)
    assert record.notes["cfl_retries"] == 1
    assert record.notes["steps_per_period"] == 2 * settings.steps_per_period
    assert record.notes["first_error"].startswith(CFL_MESSAGE)
    p = record["pressure"]
    assert np.isfinite(p).all() and 5.0 < p[0, 0].mean() < 60.0  # MPA inlet [mmHg]


def test_no_periodic_convergence_is_retried_with_more_periods():
    """A run stopped by ``max_periods`` is retried once with SLOW_CONVERGENCE_PERIODS."""
    from model.settings import preset
    from model.uq.ensemble import NO_CONVERGENCE_MESSAGE, SLOW_CONVERGENCE_PERIODS

    settings = preset("reference", max_periods=3)  # the nominal run needs 5-6 periods
    with pytest.raises(NoPeriodicConvergenceError, match=NO_CONVERGENCE_MESSAGE):
        simulate(settings=settings)
    record = model_evaluate({}, settings=settings)
    assert record.notes["max_periods"] == SLOW_CONVERGENCE_PERIODS
    assert record.notes["first_error"].startswith(NO_CONVERGENCE_MESSAGE)
    np.testing.assert_allclose(record["pressure"][0, 0].mean(), 17.2, atol=0.2)  # [mmHg]
