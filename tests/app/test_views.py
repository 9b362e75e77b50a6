"""The plot classes of app.views without a browser: the server-fitted axis ranges."""

import numpy as np
import pytest

from app import views

X = np.linspace(0.0, 0.85, 64)
KEYS = ("proximal", "mid", "distal")


def curves(scale=1.0, offset=10.0):
    return {"x": X, **{k: offset + scale * (i + 1) * np.sin(2 * np.pi * X / 0.85)
                       for i, k in enumerate(KEYS)}}


def make(y_axis_type="linear"):
    colors = dict.fromkeys(KEYS, "#000000")
    return views.CurveFigure("t", KEYS, colors, {k: k for k in KEYS}, "time [s]", "y",
                             y_axis_type=y_axis_type)


def y_range(fig):
    return fig.figure.y_range.start, fig.figure.y_range.end


def test_ranges_fit_the_curves_and_hold_still_for_small_moves():
    fig = make()
    fig.set_current(curves())
    lo, hi = y_range(fig)
    y = np.concatenate([curves()[k] for k in KEYS])
    span = y.max() - y.min()
    assert lo == pytest.approx(y.min() - views.Y_PADDING * span)
    assert hi == pytest.approx(y.max() + views.Y_PADDING * span)
    assert (fig.figure.x_range.start, fig.figure.x_range.end) == (0.0, 0.85)
    # Reset returns to the fitted range, not to the one the figure was built with
    assert (fig.figure.y_range.reset_start, fig.figure.y_range.reset_end) == (lo, hi)
    # a small move keeps the axes: the curve is seen moving against them
    fig.set_current(curves(scale=0.97, offset=10.05))
    assert y_range(fig) == (lo, hi)
    # a curve leaving the range, or shrinking to under Y_FILL of it, refits the axis
    fig.set_current(curves(offset=14.0))
    assert y_range(fig)[1] > 14.0 + 3.0
    small = curves(scale=0.2, offset=14.0)
    fig.set_current(small)
    y = np.concatenate([small[k] for k in KEYS])
    span = y.max() - y.min()
    assert y_range(fig) == pytest.approx((y.min() - views.Y_PADDING * span,
                                          y.max() + views.Y_PADDING * span))


def test_the_error_band_pins_and_solver_count_but_the_prior_band_does_not():
    fig = make()
    fig.set_current(curves())
    before = y_range(fig)
    wide = {"x": X, **{f"{k}_lo": np.full(X.size, -500.0) for k in KEYS},
            **{f"{k}_hi": np.full(X.size, 900.0) for k in KEYS}}
    fig.set_band(wide)  # the prior band never squashes the curves
    assert y_range(fig) == before
    err = {"x": X, **{f"{k}_lo": curves()[k] - 8.0 for k in KEYS},
           **{f"{k}_hi": curves()[k] + 8.0 for k in KEYS}}
    fig.set_error(err)
    lo, hi = y_range(fig)
    assert lo < 10.0 - 3.0 - 8.0 and hi > 10.0 + 3.0 + 8.0
    fig.set_error(None)  # hidden again: the axis fits the curves alone
    assert y_range(fig) == before
    fig.set_solver(curves(offset=40.0))
    assert y_range(fig)[1] > 43.0
    fig.set_solver(None)
    fig.set_pinned([curves(offset=-30.0)])
    assert y_range(fig)[0] < -33.0


def test_a_log_axis_is_fitted_in_decades_and_ignores_values_below_zero():
    fig = make("log")
    data = {"x": X, "proximal": np.full(X.size, 1e-3), "mid": np.full(X.size, 1.0),
            "distal": np.r_[np.full(X.size - 2, 10.0), 0.0, -1.0]}
    fig.set_current(data)
    lo, hi = y_range(fig)
    pad = 10.0 ** (views.Y_PADDING * 4)
    assert lo == pytest.approx(1e-3 / pad) and hi == pytest.approx(10.0 * pad)
    assert lo > 0.0


def test_an_axis_the_user_zoomed_stays_until_reset():
    fig = make()
    fig.set_current(curves())
    fitted = y_range(fig)
    rng, xr = fig.figure.y_range, fig.figure.x_range
    rng.update(start=9.0, end=9.5)  # a box zoom in the browser
    xr.update(start=0.2, end=0.3)
    fig.set_current(curves(offset=40.0))  # far outside the zoomed window
    assert y_range(fig) == (9.0, 9.5) and (xr.start, xr.end) == (0.2, 0.3)
    rng.update(start=rng.reset_start, end=rng.reset_end)  # Reset
    xr.update(start=xr.reset_start, end=xr.reset_end)
    assert y_range(fig) == fitted
    fig.set_current(curves(offset=40.0))
    assert y_range(fig)[0] > 30.0
