"""The Dashboard object without a browser: parameters in, plot sources and texts out.

Following Panel's testing guide, these build the Viewer, set parameters or fire the widget
callbacks, and assert on the state of the Bokeh sources and panes.
"""

import asyncio
import os
import re
import threading
import time
import urllib.parse
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import SimpleNamespace

import numpy as np
import panel as pn
import pytest
from panel.io.location import Location

from app import dashboard as dash_module
from app import state as st
from app.__main__ import build_parser, main
from app.dashboard import Dashboard, get_predictor, get_surrogate
from app.evaluator import FastPredictor
from app.verify import WORKER_NICE, QueueFull, SolverQueue, solve
from model.params import NAMES, SPECS, ParameterError
from model.solver import SimulationError

MODEL = dash_module.available_models()[0]


def thread_queue(workers=1, pending=2):
    return SolverQueue(workers, pending, executor_factory=lambda n: ThreadPoolExecutor(n))


def fake_solver(params, preset):
    """A 'solver' that returns the surrogate's prediction with a known pressure offset."""
    pred = get_predictor(preset).predict(params)
    record = {k: v.astype(np.float32) for k, v in pred.items()}
    record["pressure"] = record["pressure"] + np.float32(0.5)
    return {"record": record, "elapsed_s": 0.01}


def failing_solver(params, preset):
    raise SimulationError("Newton iteration did not converge at the LPA junction")


@pytest.fixture(scope="module")
def dash():
    return Dashboard(queue=thread_queue(), solver=fake_solver)


def run_async(coroutine_function, timeout=60, must_finish=False):
    """``asyncio.run`` in a fresh thread: pytest-playwright's sync API keeps an event loop
    running in the main thread once a browser test has run in the session. ``must_finish``:
    fail if it is still running after ``timeout`` seconds."""
    result = {}

    def target():
        try:
            result["value"] = asyncio.run(coroutine_function())
        except BaseException as exc:  # re-raised in the test's thread
            result["error"] = exc

    thread = threading.Thread(target=target)
    thread.start()
    thread.join(timeout=timeout)
    assert not (must_finish and thread.is_alive()), "it did not finish"
    if "error" in result:
        raise result["error"]
    return result.get("value")


def data(fig, layer="current"):
    return fig.values(layer)


# --------------------------------------------------------------------------- evaluation


def test_fast_predictor_matches_the_surrogate():
    sur = get_surrogate(MODEL)
    point = dict(sur.nominal(), K_A=9.1e5, alpha=0.85, r_min=0.004)
    fast = FastPredictor(sur).predict(point)
    # the single-point (einsum) path against the batched (BLAS) path of Surrogate.predict
    x = np.array([[point[k] for k in sur.names], [sur.nominal()[k] for k in sur.names]])
    batch = sur.predict(x)
    assert set(fast) == set(batch)
    for group in batch:  # the modes are multiplied in float32 (1e-7 relative)
        assert fast[group].shape == batch[group].shape[1:]
        np.testing.assert_allclose(fast[group], batch[group][0], rtol=0,
                                   atol=1e-5 * np.abs(batch[group][0]).max())


def test_view_predictions_come_back_from_the_cache_unchanged():
    sur = get_surrogate(MODEL)
    view = {"vessel": (3,), "tree": (1,)}
    a = dict(sur.nominal(), alpha=0.85, r_min=0.004)
    b = dict(sur.nominal(), alpha=0.80, K_A=9.0e5)
    cached, fresh = FastPredictor(sur, view_cache=2), FastPredictor(sur, view_cache=0)
    first = cached.predict_view(a, view)
    first[0]["pressure"][...] = -1.0  # a caller's change to its arrays is its own
    cached.predict_view(b, view)
    again = cached.predict_view(a, view)
    assert (cached.view_hits, cached.view_misses) == (1, 2)
    for got, want in zip(again, fresh.predict_view(a, view), strict=True):
        assert set(got) == set(want)
        for group in want:  # the same numbers, NaN outside the view
            np.testing.assert_array_equal(got[group], want[group])
    assert np.isfinite(again[0]["pressure"][3]).all()
    assert np.isnan(again[0]["pressure"][0]).all()
    # bounded: the least recently used point (b, as a was just read) goes first
    cached.predict_view(dict(a, K_V=9.0e5), view)
    cached.predict_view(a, view)
    assert (cached.view_hits, cached.view_misses) == (2, 3)
    cached.predict_view(b, view)
    assert (cached.view_hits, cached.view_misses) == (2, 4)
    assert fresh.view_hits == 0


# --------------------------------------------------------------------------- controls


def test_served_slider_changes_are_applied_at_the_next_loop_turn(dash):
    # Panel applies a browser change after the widget's debounce (20 ms for its sliders),
    # which was a fifth of a served slider move's round trip: the dashboard's sliders apply
    # theirs at once. Panel's own server-change path is driven with a stand-in document.
    from panel.io.state import state as pn_state

    class Document:
        session_context = True

        def __init__(self):
            self.delays = []

        def add_timeout_callback(self, callback, delay_ms):
            self.delays.append(delay_ms)

    for name, slider in dash._sliders.items():
        doc = Document()
        try:
            slider._server_change(doc, "ref", None, "value", slider.value, slider.value)
        finally:
            slider._events.clear()
            pn_state._change_callbacks.pop(doc, None)
        assert doc.delays == [0], name
    doc = Document()  # Panel's own slider waits (the stand-in sees Panel's path)
    plain = pn.widgets.FloatSlider(start=0.0, end=1.0)
    try:
        plain._server_change(doc, "ref", None, "value", 0.0, 0.5)
    finally:
        pn_state._change_callbacks.pop(doc, None)
    assert doc.delays and doc.delays[0] > 0


def test_sliders_cover_the_table2_ranges_with_units(dash):
    sur = get_surrogate(MODEL)
    assert list(dash._sliders) == [*NAMES, "cardiac_output", "la_mean_pressure"]
    for name in NAMES:
        slider = dash._sliders[name]
        assert (slider.start, slider.end) == sur.bounds[name]
        assert slider.value == SPECS[name].nominal
    assert dash._sliders["K_A"].label == "K_A [dyn/cm²]"
    assert dash._sliders["r_min"].label == "r_min [cm]"
    assert dash._sliders["alpha"].label == "alpha"


def test_slider_move_updates_every_view(dash):
    before = {k: data(f) for k, f in dash._figs.items()}
    distal = {k: data(f) for k, f in dash._distal.items()}
    readout = dash._readout_pane.object
    dash._sliders["K_A"].value = 9.0e5  # as the browser would
    try:
        assert dash.K_A == 9.0e5 and dash.scenario == "custom"
        for k, f in dash._figs.items():  # (the MPA inflow itself is prescribed)
            after = data(f)
            assert any(not np.allclose(after[c], before[k][c]) for c in f.keys), k
        for k, f in dash._distal.items():
            # the proximal stiffness barely moves the trees' mean profiles (the mean flow
            # through them is steady; 1e-5 of the distal pressure here), but they are redrawn
            # at the new point
            assert not np.array_equal(data(f)["alpha"], distal[k]["alpha"]), k
        assert dash._readout_pane.object != readout
        pressure = data(dash._figs["pressure"])
        expected = get_predictor(MODEL).predict(dash.point())["pressure"][0]
        np.testing.assert_allclose(pressure["mid"], expected[1])
        assert dash.last_update_s < 1.0
    finally:
        dash.scenario = "nominal"
    assert dash.K_A == 7.0e5


def test_readout_matches_the_prediction(dash):
    r = dash.readout()
    p = dash.prediction
    assert r.mean == pytest.approx(p["pressure"][0, 0].mean())
    # cardiac output is the boundary input; the surrogate's mean MPA flow agrees with it
    assert r.cardiac_output == dash.cardiac_output
    assert r.cardiac_output == pytest.approx(p["flow"][0, 0].mean() * 0.06, rel=2e-3)
    assert r.pvr_wood == pytest.approx((r.mean - dash.la_mean_pressure) / dash.cardiac_output)
    assert f"{r.mean:.1f}" in dash._readout_pane.object
    assert "dyn·s·cm⁻⁵" in dash._readout_pane.object


def test_scenarios_set_the_sliders(dash):
    dash.scenario = "rarefaction"
    try:
        assert (dash.alpha, dash.beta) == (0.81, 0.61)
        assert dash._sliders["alpha"].value == 0.81
        assert "Lower radius scaling factors" in dash._scenario_text.object
        dash.scenario = "stiff_arteries"
        assert dash.K_A == 1.0e6 and dash.alpha == 0.83
    finally:
        dash.scenario = "nominal"
    assert dash.point() == get_surrogate(MODEL).nominal()


def test_vessel_pick_by_tap_and_dropdown(dash):
    try:
        dash._schematic._vessel_tapped("indices", [], [dash_module._VESSELS.index("RIA")])
        assert dash.vessel == "RIA" and dash._vessel_widget.value == "RIA"
        assert dash._figs["pressure"].figure.title.text == "Pressure at RIA"
        assert dash.tree in ("RIA_D1", "RIA_D2")
        assert "at RIA" in dash._sobol.figure.title.text
        # a tap on empty space keeps the pick
        dash._schematic._vessel_tapped("indices", [3], [])
        assert list(dash._schematic.segments.selected.indices) == [
            dash_module._VESSELS.index("RIA")]
        dash._vessel_widget.value = "LSV_D2"
        assert dash.vessel == "LSV_D2" and dash.tree == "LSA_D2"
        assert dash._figs["wave"].figure.title.text == "Wave intensity at LSV_D2 (proximal)"
        dash._schematic._tree_tapped("indices", [], [0])
        assert dash.tree == dash_module._TREES[0]
        assert "Structured tree LIA_D1 → LIV_D1" in dash._distal_card_title.object
    finally:
        dash.param.update(vessel="MPA", tree="RIA_D1")


def test_sensitivity_bars(dash):
    sur = get_surrogate(MODEL)
    dash.param.update(sensitivity="cs", location="mid")
    try:
        first, total = sur.sobol("cs", vessel="MPA")
        np.testing.assert_allclose(dash._sobol.source.data["first"], first[:, 1])
        np.testing.assert_allclose(dash._sobol.source.data["total"], total[:, 1])
        dash.sensitivity = "pressure"
        g = sur.generalized("pressure", axis="time", vessel="MPA")
        np.testing.assert_allclose(dash._sobol.source.data["total"], g.total[:, 1])
        assert "generalized" in dash._sobol_sub.object
    finally:
        dash.param.update(sensitivity="pressure", location="proximal")


def test_prior_band_is_the_5_95_quantile_range_never_below_zero(dash):
    bands = dash_module._prior_bands(MODEL)
    band = data(dash._figs["flow"], "band")
    np.testing.assert_allclose(band["distal_hi"], bands["flow"][1][0, 2])
    pred = dash.prediction
    for group in ("pressure", "distal_pressure", "distal_wss", "distal_cs", "distal_flow"):
        lo, hi = bands[group]
        assert np.all(lo >= 0.0) and np.all(hi >= lo), group
    # the nominal curve lies inside its prior band nearly everywhere
    lo, hi = bands["pressure"]
    inside = (lo <= pred["pressure"]) & (pred["pressure"] <= hi)
    assert inside.mean() > 0.9
    for fig in (*dash._figs.values(), *dash._distal.values()):
        values = data(fig, "band") if fig.band is not None else {}
        for key, arr in values.items():
            if key.endswith("_lo") and fig is not dash._figs["flow"] and \
                    fig is not dash._figs["wss"]:
                assert np.all(arr >= 0.0), key
    # the axes fit the current curves (the band is left out: tests/app/test_views.py)
    for fig in (*dash._figs.values(), *dash._distal.values()):
        y = np.concatenate([np.asarray(v, dtype=float) for v in fig.current.data["ys"]])
        y = y[np.isfinite(y) & (y > 0 if fig.figure.y_scale.__class__.__name__ ==
                                "LogScale" else True)]
        assert fig.figure.y_range.start <= y.min() and y.max() <= fig.figure.y_range.end


def test_pin_keeps_curves_and_follows_the_vessel(dash):
    assert len(dash._figs["pressure"].pinned.data["xs"]) == 0
    dash._pin_button.clicks += 1
    pinned = data(dash._figs["pressure"], "pinned")
    dash.K_A = 8.0e5
    try:
        np.testing.assert_allclose(data(dash._figs["pressure"], "pinned")["mid"], pinned["mid"])
        assert "pin 1 (Nominal)" in dash._readout_pane.object and "pin 1: Nominal" in \
            dash._legend_pane.object
        dash.vessel = "LPA"
        expected = dash.pins[0]["pred"]["pressure"][1, 1]
        np.testing.assert_allclose(data(dash._figs["pressure"], "pinned")["mid"], expected)
        dash._unpin_button.clicks += 1
        assert len(dash._figs["pressure"].pinned.data["xs"]) == 0
    finally:
        dash.param.update(K_A=7.0e5, vessel="MPA")


def test_csv_download_holds_the_readouts_and_names_the_view(dash):
    import io

    import pandas as pd

    text = dash._csv().getvalue()
    assert text.startswith("# source: pulmo-uq dashboard")
    assert "# K_A: 700000 dyn/cm^2" in text and "# scenario: nominal" in text
    assert "# cardiac_output: 6.86105 L/min" in text
    header = len(NAMES) + 2 + 3  # inputs, source, scenario, class
    assert text.count("\n") == 78_733 + 9 + 1 + header  # values, readouts, names, header
    table = pd.read_csv(io.StringIO(text), comment="#", low_memory=False)
    readouts = table[table["axis"] == "readout"].set_index("quantity")["value"]
    r = dash.readout()
    assert readouts["mean_pa_pressure"] == pytest.approx(r.mean, rel=1e-6)
    assert readouts["pvr"] == pytest.approx(r.pvr_wood, rel=1e-6)
    assert readouts["cardiac_output"] == pytest.approx(r.cardiac_output, rel=1e-6)
    assert dash._download.filename == f"pulmo_{MODEL}_nominal.csv"
    try:
        dash.scenario = "rarefaction"
        assert dash._download.filename == f"pulmo_{MODEL}_rarefaction_alpha-0.81_beta-0.61.csv"
        dash.K_A = 9.0e5
        assert dash._download.filename == (f"pulmo_{MODEL}_custom_K_A-9e5_alpha-0.81_"
                                           "beta-0.61.csv")
    finally:
        dash.scenario = "nominal"


def test_public_plots_and_save(dash, tmp_path):
    plots = dash.plots
    assert list(plots) == list(Dashboard.PLOT_NAMES)
    assert all(isinstance(p, pn.pane.Bokeh) for p in plots.values())
    assert plots["pressure"].object is dash._figs["pressure"].figure
    path = dash.save(tmp_path / "pressure.html", plot="pressure")
    page = path.read_text()
    assert "<html" in page.lower() and "fig-pressure" in page
    assert len(page) > 1_000_000  # one plot: Bokeh inline, opens offline
    csv = dash.save(tmp_path / dash.csv_filename())
    assert csv.read_text() == dash.csv_text()
    with pytest.raises(ValueError, match="unknown plot"):
        dash.save(tmp_path / "x.html", plot="nope")
    with pytest.raises(ValueError, match=".html or .csv"):
        dash.save(tmp_path / "x.png")


def test_save_the_whole_dashboard(tmp_path):
    d = Dashboard(scenario="rarefaction")
    page = d.save(tmp_path / "handout.html").read_text()
    assert "Microvascular rarefaction" in page and "fig-distal_cs" in page


# --------------------------------------------------------------------------- verify


def test_verify_overlays_the_solver_and_reports_rms():
    d = Dashboard(queue=thread_queue(), solver=fake_solver)
    run_async(d._verify)
    text = d._verify_alert.object
    assert d._verify_alert.visible and d._verify_alert.alert_type == "success"
    assert "pressure RMS error 0.5 mmHg" in text
    assert re.search(r"flow RMS error [0-9.e-]+ mL/s \([0-9.e-]+ %\); WSS RMS error", text)
    assert d.last_errors["flow"].rms < 1e-4  # float32 rounding only
    solver = data(d._figs["pressure"], "solver")
    np.testing.assert_allclose(solver["proximal"], d.prediction["pressure"][0, 0] + 0.5,
                               rtol=1e-6)
    assert len(d._distal["distal_cs"].solver.data["xs"][0]) == 100
    assert d._figs["wave"]._solver_lines.visible
    assert "full solver" in d._legend_pane.object and "solver:" in d._readout_pane.object
    assert not d._verify_button.disabled and not d._cancel_button.visible
    # moving a slider clears the overlay but keeps the numbers, marked as stale
    d.beta = 0.65
    assert len(d._figs["pressure"].solver.data["xs"]) == 0
    assert d._verify_alert.object.startswith("*Last verification, for earlier parameters:*")


def test_verify_reports_solver_failures():
    d = Dashboard(queue=thread_queue(), solver=failing_solver)
    run_async(d._verify)
    assert d._verify_alert.alert_type == "danger"
    assert "The full solver failed** (SimulationError): Newton iteration" in \
        d._verify_alert.object
    assert len(d._figs["pressure"].solver.data["xs"]) == 0


def test_verify_when_the_queue_is_full_and_cancel():
    gate = threading.Event()
    queue = thread_queue(workers=1, pending=2)
    blocker = queue.submit(gate.wait, 30)
    d = Dashboard(queue=queue, solver=fake_solver)

    async def run():
        task = asyncio.create_task(d._verify())
        await asyncio.sleep(0.6)
        assert d._job is not None and d._cancel_button.visible
        assert "The solver is busy: 1 run ahead of yours" in d._verify_text.object
        assert d._verify_button.disabled
        full = Dashboard(queue=queue, solver=fake_solver)  # a second user: queue is full
        await full._verify()
        assert full._verify_alert.alert_type == "warning"
        assert "Solver busy" in full._verify_alert.object
        d._cancel_button.clicks += 1
        await asyncio.wait_for(task, 5)

    try:
        run_async(run)
    finally:
        gate.set()
    blocker.result(timeout=5)
    assert d._job is None and not d._verify_button.disabled
    assert "Verification cancelled." in d._verify_text.object
    assert not d._verify_alert.visible


def test_solver_queue_bounds_and_positions():
    gate = threading.Event()
    queue = thread_queue(workers=1, pending=3)
    futures = [queue.submit(gate.wait, 30) for _ in range(3)]
    try:
        assert queue.pending == 3 and queue.busy()
        assert [queue.position(f) for f in futures] == [0, 1, 2]
        with pytest.raises(QueueFull, match="at most 3"):
            queue.submit(gate.wait, 30)
        assert queue.cancel(futures[2]) and queue.pending == 2
        assert not queue.cancel(futures[0])  # running: released, not stopped
    finally:
        gate.set()
    futures[1].result(timeout=5)
    assert queue.pending == 0 and not queue.busy()
    queue.shutdown()
    with pytest.raises(ValueError):
        SolverQueue(2, 1)


def test_solver_queue_replaces_a_pool_whose_worker_died():
    queue = SolverQueue(1, 2)  # the server's own kind: spawned worker processes
    try:
        first = queue.submit(os.getpid).result(timeout=60)
        with pytest.raises(BrokenProcessPool):
            queue.submit(os._exit, 1).result(timeout=60)  # the worker dies mid-run
        assert queue.pending == 0
        second = queue.submit(os.getpid).result(timeout=60)  # a fresh pool, not refused
        assert second != first
    finally:
        queue.shutdown()


def test_solver_queue_cancels_every_waiting_run_of_a_process_pool():
    # a ProcessPoolExecutor marks more runs than it has workers as running (its call
    # queue); the queue must keep them itself, so that a closed page's waiting solve can
    # still be withdrawn
    queue = SolverQueue(1, 4)
    try:
        futures = [queue.submit(time.sleep, 1.0) for _ in range(4)]
        deadline = time.monotonic() + 60
        while not futures[0].running() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert futures[0].running() and not any(f.running() for f in futures[1:])
        assert [queue.position(f) for f in futures] == [0, 1, 2, 3]
        assert all(queue.cancel(f) for f in futures[1:]) and queue.pending == 1
        assert not queue.cancel(futures[0])  # running: released, not stopped
        assert futures[0].result(timeout=60) is None and queue.pending == 0
    finally:
        queue.shutdown()


def test_a_run_waiting_when_its_worker_died_starts_on_a_fresh_pool():
    queue = SolverQueue(1, 2)
    try:
        first = queue.submit(os.getpid).result(timeout=60)
        dying = queue.submit(os._exit, 1)
        waiting = queue.submit(os.getpid)  # waits behind the run that kills its worker
        with pytest.raises(BrokenProcessPool):
            dying.result(timeout=60)
        assert waiting.result(timeout=60) not in (first, None)
        assert queue.pending == 0
    finally:
        queue.shutdown()


def test_solver_queue_shutdown_cancels_waiting_runs():
    gate = threading.Event()
    queue = thread_queue(workers=1, pending=3)
    running = queue.submit(gate.wait, 30)
    waiting = queue.submit(gate.wait, 30)
    queue.shutdown()
    gate.set()
    assert waiting.cancelled() and queue.pending == 0
    assert running.result(timeout=5) is True


@pytest.mark.skipif(not hasattr(os, "nice"), reason="scheduling priority is POSIX")
def test_solver_workers_run_at_a_lower_priority_than_the_server():
    queue = SolverQueue(1, 2)  # the server's own kind: spawned worker processes
    try:
        worker = queue.submit(os.nice, 0).result(timeout=60)
    finally:
        queue.shutdown()
    assert worker == min(19, os.nice(0) + WORKER_NICE)
    assert WORKER_NICE >= 10  # a solve yields the cores to the pages' moves


def test_solve_refuses_invalid_parameters_before_running():
    with pytest.raises(ParameterError, match="alpha"):
        solve({"alpha": 0.99}, "reference")


# --------------------------------------------------------------------------- URL


def test_url_is_read_clamped_and_written():
    loc = Location(search="?K_A=abc&alpha=5&vessel=LPA&scenario=nominal")
    d = Dashboard(location=loc)
    assert d._url_alert.visible
    assert "K_A = 'abc' is not a number" in d._url_alert.object
    assert "clamped to 0.92" in d._url_alert.object
    assert (d.vessel, d.alpha, d.K_A) == ("LPA", 0.92, 7.0e5)
    assert d.scenario == "custom"
    assert "alpha=0.92" in loc.search and "K_A=700000.0" in loc.search
    assert f"model={d.model}" in loc.search and "vessel=LPA" in loc.search
    d.r_min = 0.005
    assert "r_min=0.005" in loc.search
    d.tree = "LIA_D2"
    assert "tree=LIA_D2" in loc.search
    # the browser goes back to another link: applied, clamped, reported
    loc.search = "?vessel=RSV&K_V=1e9"
    assert d.vessel == "RSV" and d.K_V == 1.105e6
    assert "K_V = 1e9" in d._url_alert.object
    assert "K_V=1105000.0" in loc.search


def test_unavailable_model_falls_back_with_a_message(monkeypatch):
    # a checkout that ships only the reference surrogate
    monkeypatch.setattr(dash_module, "available_models", lambda: ("reference",))
    d = Dashboard(model="corrected")
    assert d.model == "reference"
    assert d._url_alert.visible and "not available yet" in d._url_alert.object
    assert ("The corrected, boundary-corrected and boundary-reference surrogates are not "
            "shipped yet") in d._model_note.object
    assert d._model_widget.options == {"Reference": "reference"}


def test_ten_input_model_is_offered_and_verified_with_its_preset():
    # the shipped ten-input corrected surrogate: its own button, live boundary sliders, and
    # Verify runs the corrected solver preset with the two boundary inputs
    if "boundary-corrected" not in dash_module.available_models():
        pytest.fail("the ten-input corrected surrogate is not shipped")
    seen = {}

    def solver(params, preset):
        seen.update(params, preset=preset)
        return fake_solver(params, "boundary-corrected")

    d = Dashboard(model="boundary-corrected", queue=thread_queue(), solver=solver)
    assert d._model_widget.options["Corrected + CO/wedge"] == "boundary-corrected"
    assert d.boundary_live and not d._sliders["cardiac_output"].disabled
    base = d.readout().mean
    d.la_mean_pressure = 15.0
    assert d.readout().mean > base + 5.0  # a raised wedge pressure raises mean PA pressure
    run_async(d._verify)
    assert seen["preset"] == "corrected" and seen["la_mean_pressure"] == 15.0
    assert st.solver_preset("boundary-reference") == "reference"


def test_model_selector_switches_surrogates(monkeypatch):
    # stand in a second shipped preset ('corrected') by the one there is
    real = get_surrogate(MODEL)
    monkeypatch.setattr(dash_module, "available_models", lambda: ("corrected", "reference"))
    monkeypatch.setattr(dash_module, "get_surrogate", lambda preset: real)
    monkeypatch.setattr(dash_module, "get_predictor", lambda preset: get_predictor(MODEL))
    # a private cache of Sobol' indices: the shared one must not remember the stand-in
    monkeypatch.setattr(dash_module, "_sensitivity",
                        dash_module.functools.lru_cache(maxsize=64)(
                            dash_module._sensitivity.__wrapped__))
    d = Dashboard(queue=thread_queue(), solver=fake_solver)
    assert d.model == "corrected" and "corrected surrogate" in d._header.object
    assert d._model_widget.options == {"Corrected": "corrected", "Reference": "reference"}
    assert "The boundary-corrected and boundary-reference surrogates are not shipped" in \
        d._model_note.object
    run_async(d._verify)
    assert d._solver_record is not None
    d._model_widget.value = "reference"
    assert d.model == "reference" and "reference surrogate" in d._header.object
    assert d._solver_record is None and not d._verify_alert.visible
    assert len(d._figs["pressure"].solver.data["xs"]) == 0
    assert d._download.filename == "pulmo_reference_nominal.csv"


def test_no_surrogate_at_all(monkeypatch):
    monkeypatch.setattr(dash_module, "available_models", lambda: ())
    d = Dashboard()
    text = d.__panel__().objects[1].object
    assert "No surrogate is shipped yet" in text


# --------------------------------------------------------------------------- entry point


def test_command_line():
    args = build_parser().parse_args(["--port", "6001", "--no-show"])
    assert (args.port, args.address, args.no_show) == (6001, "127.0.0.1", True)
    assert main(["--port", "0"]) == 2


def test_the_server_is_started_with_options_panel_and_bokeh_know(monkeypatch):
    # pn.serve passes unknown keywords down to Bokeh, whose server swallows them: a
    # misspelt option (the closed-session clean-up once was) changes nothing, silently
    import inspect
    import logging
    import signal

    from bokeh.server.server import _ServerOpts
    from bokeh.server.tornado import BokehTornado
    from panel.io import server as pn_server

    import app.verify as verify_module

    seen, serve = {}, pn.serve
    monkeypatch.setattr(pn, "serve", lambda apps, **kwargs: seen.update(kwargs))
    monkeypatch.setattr(signal, "signal", lambda *args: None)
    submitted, warmed = [], []
    monkeypatch.setattr(dash_module, "warm_classes", warmed.append)
    monkeypatch.setattr(verify_module, "QUEUE", SimpleNamespace(
        submit=lambda fn, *args: submitted.append(fn), shutdown=lambda: None))
    handlers = list(logging.getLogger("app").handlers)
    import gc

    frozen = gc.get_freeze_count()
    try:
        assert main(["--no-show", "--port", "6011"]) == 0
        # start-up's objects are out of the collector's generations before serving
        assert gc.get_freeze_count() > frozen
    finally:
        gc.unfreeze()
        logging.getLogger("app").handlers[:] = handlers
    known = set(_ServerOpts.properties())
    for fn in (serve, pn_server.get_server, BokehTornado.__init__):
        known |= {name for name, p in inspect.signature(fn).parameters.items()
                  if p.kind is not inspect.Parameter.VAR_KEYWORD}
    assert set(seen) <= known, sorted(set(seen) - known)
    assert seen["check_unused_sessions_milliseconds"] <= 1000
    assert 2000 <= seen["unused_session_lifetime_milliseconds"] <= 5000
    assert (seen["port"], seen["address"], seen["num_procs"]) == (6011, "127.0.0.1", 1)
    assert submitted == [verify_module.warm_up]  # one process: its solver starts at once
    assert warmed == [dash_module.available_models()[0]]  # a page built before serving


def test_after_the_warm_up_a_new_page_fills_no_class_cache():
    # a new session's build must not fill param's class-level caches while Bokeh's worker
    # threads apply other pages' messages (a build once failed with "dictionary changed
    # size during iteration"): the server builds one page first; a fresh interpreter
    # shows that a second page, of another surrogate, with the served page's own
    # components, rendered, then fills none
    import subprocess
    import sys
    from pathlib import Path

    code = """
from app.dashboard import available_models, param_classes_filled, warm_classes
before = param_classes_filled()
warm_classes(available_models()[0])
warm = param_classes_filled()
warm_classes(available_models()[-1])  # a second page, rendered as a served one is
print(len(warm - before), sorted(c.__name__ for c in param_classes_filled() - warm))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=Path(dash_module.__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr[-2000:]
    filled, new = out.stdout.strip().split(" ", 1)
    assert int(filled) > 0 and new == "[]", out.stdout


XSS = ["<script>alert(1)</script>", "<img src=x onerror=alert(1)>",
       "[link](javascript:alert(1))", "**bold** `code` <b>b</b> &amp;"]


@pytest.mark.parametrize("payload", XSS)
def test_link_text_is_shown_escaped_never_as_markup(payload):
    import urllib.parse

    quoted = urllib.parse.quote(payload)
    loc = Location(search=f"?vessel={quoted}&model={quoted}&alpha={quoted}&{quoted}=1")
    d = Dashboard(location=loc)
    html_text = d._url_alert.object
    assert d._url_alert.visible and isinstance(d._url_alert, pn.pane.HTML)
    # every '<' of the page's notice is one of the notice's own tags
    tags = [t.split(">")[0].split()[0] for t in html_text.split("<")[1:]]
    assert set(tags) <= {"div", "/div", "b", "/b", "ul", "/ul", "li", "/li"}, tags
    assert dash_module.escape(payload[:32]) in html_text
    assert (d.vessel, d.alpha) == ("MPA", 0.83)


def test_solver_failure_text_is_shown_literally_in_markdown():
    text = dash_module.markdown_plain("<img src=x onerror=alert(1)> [a](javascript:x) **b**")
    import html

    # the pane sends its HTML escaped once more to the browser, which sets it as innerHTML
    rendered = html.unescape(pn.pane.Markdown(text)._transform_object(text)["object"])
    assert "<img" not in rendered and "<a" not in rendered and "<strong>" not in rendered
    assert "&lt;img src=x onerror=alert(1)&gt;" in rendered and "**b**" in rendered


def test_prepare_server_lets_a_long_number_reach_the_app_reader():
    import sys

    from panel.util import parse_query

    before = sys.get_int_max_str_digits()
    try:
        dash_module.prepare_server()
        assert parse_query("?K_A=" + "1" * 60000)["K_A"] > 0  # Panel's parser, as in a session
    finally:
        sys.set_int_max_str_digits(before)


# --------------------------------------------------------------------------- error bands


def test_error_band_surrounds_the_curves_and_readouts_carry_it():
    d = Dashboard()
    err = d.prediction_error
    assert err is not None and set(err) == set(d.prediction)
    band = d._figs["pressure"].values("error")
    current = data(d._figs["pressure"], "current")
    for loc in ("proximal", "mid", "distal"):
        assert np.all(band[f"{loc}_lo"] < current[loc]) and np.all(current[loc] < band[f"{loc}_hi"])
    assert d._figs["pressure"]._error_patches.visible
    e = d.readout_error()
    r = d.readout()
    assert 0 < e.mean < 0.2 * r.mean and e.pvr_wood > 0
    assert f"{r.mean:.1f}<span class='pm'" in d._readout_pane.object
    assert f"± {e.mean:.1f}" in d._readout_pane.object
    assert "surrogate 90 % error band" in d._legend_pane.object
    assert "Measured on" in d._accuracy_pane.object and "(a)" in d._accuracy_pane.object


def test_verify_says_whether_the_solver_fell_inside_the_band():
    d = Dashboard(queue=thread_queue(), solver=fake_solver)  # solver = surrogate + 0.5 mmHg
    run_async(d._verify)
    text = d._verify_alert.object
    m = re.search(r"inside the surrogate's 90 % band at (\d+) % of these outputs \(pressure "
                  r"(\d+) %, flow (\d+) %, WSS (\d+) %\); mean PAP ([0-9.]+) mmHg vs ([0-9.]+) ± "
                  r"([0-9.]+): \*\*(inside|outside)\*\* the band", text)
    assert m, text
    assert int(m.group(3)) == 100 and int(m.group(4)) == 100  # flow and WSS are the same
    half = d.readout_error().mean
    assert (m.group(8) == "inside") == (0.5 <= half)


# --------------------------------------------------------------------------- boundary inputs


def test_boundary_sliders_follow_the_shipped_surrogate(dash):
    sur = get_surrogate(MODEL)
    ten = {"cardiac_output", "la_mean_pressure"} <= set(sur.names)
    co, la = dash._sliders["cardiac_output"], dash._sliders["la_mean_pressure"]
    assert co.label == "Cardiac output [L/min]"
    assert la.label == "Left-atrial (wedge) pressure [mmHg]"
    assert (co.start, co.end, la.start, la.end) == (3.5, 8.5, 4.0, 22.0)
    assert dash.boundary_live is ten
    assert co.disabled is not ten and la.disabled is not ten
    offered = set(dash._scenario_widget.options.values())
    boundary_scenarios = {"exercise", "post_capillary", "combined"}
    if ten:
        assert boundary_scenarios <= offered
    else:  # fixed, with a plain note of the values, and no scenario that needs them
        assert (dash.cardiac_output, dash.la_mean_pressure) == pytest.approx((6.861, 5.895),
                                                                             abs=1e-3)
        assert "Fixed at 6.86 L/min and 5.9 mmHg" in dash._boundary_note.object
        assert not boundary_scenarios & offered


def test_ten_input_surrogate_drives_the_boundary_sliders(ten_input_dashboard):
    calls = []

    def solver(params, preset):
        calls.append(dict(params))
        return fake_solver(params, preset)

    d = ten_input_dashboard.Dashboard(queue=thread_queue(), solver=solver)
    assert d.boundary_live and not d._sliders["cardiac_output"].disabled
    assert "sliders change the prediction" in d._boundary_note.object
    flow0 = d.prediction["flow"][0, 0].mean()
    d._sliders["cardiac_output"].value = 5.0  # as the browser would
    assert d.cardiac_output == 5.0 and d.scenario == "custom"
    assert d.prediction["flow"][0, 0].mean() == pytest.approx(flow0 * 5.0 / 6.861, rel=0.02)
    r = d.readout()
    assert r.cardiac_output == 5.0
    assert r.pvr_wood == pytest.approx((r.mean - d.la_mean_pressure) / 5.0)
    assert "5.00 <small>L/min" in d._readout_pane.object
    d.la_mean_pressure = 18.0
    assert d.readout().la_mean == 18.0 and "post-capillary" in d._readout_pane.object
    # the Verify button hands both boundary inputs to the solver
    run_async(d._verify)
    assert calls[-1]["cardiac_output"] == 5.0 and calls[-1]["la_mean_pressure"] == 18.0
    assert set(calls[-1]) == set(NAMES) | {"cardiac_output", "la_mean_pressure"}
    # the teaching scenarios of the boundary inputs are offered and set the sliders
    d.scenario = "exercise"
    assert d.cardiac_output == 8.5 and d.la_mean_pressure == pytest.approx(5.895, abs=1e-3)
    d.scenario = "combined"
    assert (d.alpha, d.beta, d.la_mean_pressure) == (0.81, 0.61, 20.0)
    # the Sobol' bars include the boundary inputs, and the MPA inflow now varies
    d.param.update(sensitivity="flow", vessel="MPA", location="proximal")
    assert list(d._sobol.source.data["name"])[-2:] == ["CO", "LAP"]
    assert d.sobol_reason() is None and d._sobol_slot.objects == [d._panes["sobol"]]


def test_solve_hands_the_boundary_inputs_to_simulate(monkeypatch):
    import model.solver

    seen = {}

    def fake_simulate(params, **kwargs):
        seen.update(params=dict(params), **kwargs)
        raise SimulationError("stop here")

    monkeypatch.setattr(model.solver, "simulate", fake_simulate)
    with pytest.raises(SimulationError):
        solve({"alpha": 0.85, "cardiac_output": 5.0, "la_mean_pressure": 12.0}, "corrected")
    assert seen["params"] == {"alpha": 0.85}
    assert (seen["cardiac_output"], seen["la_mean_pressure"]) == (5.0, 12.0)
    with pytest.raises(SimulationError):
        solve({"alpha": 0.85}, "corrected")  # an 8-input surrogate: the waveforms as loaded
    assert seen["cardiac_output"] is None and seen["la_mean_pressure"] is None


def test_scenario_texts_hold_for_the_values_shown():
    """Every claim of every offered scenario's text, against the readout the page shows."""
    for model in dash_module.available_models():
        d = Dashboard(model=model)
        nominal = d.readout()
        cs0 = float(np.mean(d.prediction["distal_cs"][d._tree_index()]))
        offered = d._scenarios()
        if not d.boundary_live:
            assert not {"exercise", "post_capillary", "combined"} & set(offered)
        for key, scenario in offered.items():
            d.scenario = key
            shown = d.readout()
            assert f"{shown.mean:.1f}" in d._readout_pane.object
            values = st.scenario_values(shown, nominal,
                                        float(np.mean(d.prediction["distal_cs"][
                                            d._tree_index()])), cs0)
            assert st.check_claims(scenario, values) == [], (model, key)
            assert dash_module.escape(scenario.description) in d._scenario_text.object


# --------------------------------------------------------------------------- honest displays


def test_empty_sobol_charts_say_why(dash):
    try:
        dash.param.update(sensitivity="flow", vessel="MPA", location="proximal")
        if dash.boundary_live:
            assert dash.sobol_reason() is None
        else:
            assert dash.sobol_reason().startswith("Prescribed inflow: no variance")
            assert dash._sobol_slot.objects == [dash._sobol_reason]
            assert "Prescribed inflow" in dash._sobol_reason.object
        dash.param.update(sensitivity="pressure", vessel="LSV")
        if not dash.boundary_live:
            assert dash.sobol_reason().startswith("Prescribed left-atrial pressure")
        dash.location = "mid"
        assert dash.sobol_reason() is None
        assert dash._sobol_slot.objects == [dash._panes["sobol"]]
    finally:
        dash.param.update(sensitivity="pressure", vessel="MPA", location="proximal")


def test_the_presets_are_explained_next_to_the_switch(dash):
    text = dash._model_help.object
    assert "Corrected" in text and "Reference" in text and "published" in text


# --------------------------------------------------------------------------- state you can trust


def test_keywords_give_the_same_view_as_the_url():
    d = Dashboard(scenario="rarefaction")
    assert (d.alpha, d.beta, d.scenario) == (0.81, 0.61, "rarefaction")
    assert Dashboard(alpha=0.81, beta=0.61).scenario == "rarefaction"
    assert Dashboard(alpha=0.81).scenario == "custom"
    keywords = {"K_A": 9.0e5, "vessel": "LSV", "location": "distal", "sensitivity": "cs",
                "pins": ["rarefaction", "nominal"]}
    by_keywords = Dashboard(**keywords)
    search = "?K_A=900000&vessel=LSV&location=distal&sensitivity=cs&pins=rarefaction,nominal"
    by_url = Dashboard(url=Location(search=search))
    assert by_keywords.view_state() == by_url.view_state()
    state = by_url.view_state()
    assert (state.tree, state.location, state.sensitivity) == ("LSA_D1", "distal", "cs")
    assert state.pins == ("rarefaction", "nominal") and len(by_url.pins) == 2
    with pytest.raises(ValueError, match="Unknown vessel 'AORTA'"):
        Dashboard(vessel="AORTA")


def test_every_choice_is_in_the_url_and_a_link_restores_it():
    loc = Location(search="")
    d = Dashboard(url=loc)
    d.param.update(vessel="RIV", location="mid", sensitivity="wss", scenario="stiff_veins")
    d._pin_button.clicks += 1
    d.K_A = 8.0e5
    d._pin_button.clicks += 1
    query = dict(urllib.parse.parse_qsl(loc.search[1:]))
    assert query["location"] == "mid" and query["sensitivity"] == "wss"
    assert query["vessel"] == "RIV" and query["tree"] in dash_module._VESSEL_TREES["RIV"]
    assert query["pins"] == "stiff_veins,K_A:800000.0;K_V:1080000.0"
    again = Dashboard(url=Location(search=loc.search))
    assert again.view_state() == d.view_state()
    assert [p["label"] for p in again.pins] == ["Stiffened proximal veins",
                                                "K_A = 8e5, K_V = 1.08e6"]
    np.testing.assert_allclose(data(again._figs["pressure"], "pinned")["mid"],
                               data(d._figs["pressure"], "pinned")["mid"])


def test_bad_url_notice_clears_on_the_next_change():
    loc = Location(search="?K_A=abc&vessel=AORTA")
    d = Dashboard(url=loc)
    assert d._url_alert.visible and "AORTA" in d._url_alert.object
    d.alpha = 0.85
    assert not d._url_alert.visible
    loc.search = "?vessel=nonsense"  # a new bad link: reported again
    assert d._url_alert.visible and "nonsense" in d._url_alert.object
    d.location = "mid"
    assert not d._url_alert.visible


def test_back_and_forward_restore_the_view():
    from app.history import BrowserHistory

    loc = Location(search="")
    d = Dashboard(url=loc)
    d._history = history = BrowserHistory()
    history.param.watch(d._history_popped, ["pops"])
    d.param.update(vessel="LPA", scenario="rarefaction", sensitivity="cs")
    d._flush_url()
    assert "vessel=LPA" in history.push
    # the browser goes back to an entry of the nominal view at the RSV
    entry = "?" + urllib.parse.urlencode(dash_module.st.ViewState(
        d._nominal(), d.model, "nominal", "RSV", "RSA_D1", "distal", "flow").to_query())
    history.param.update(popped=entry, pops=history.pops + 1)
    assert (d.vessel, d.tree, d.scenario, d.alpha) == ("RSV", "RSA_D1", "nominal", 0.83)
    assert (d.location, d.sensitivity) == ("distal", "flow")
    assert history.push == entry  # nothing new pushed: Forward still works
    assert not d._url_alert.visible


def test_vessel_in_a_link_picks_its_tree_side():
    d = Dashboard(url=Location(search="?vessel=LPA"))
    assert d.tree in dash_module._VESSEL_TREES["LPA"] and d.tree.startswith("L")
    d = Dashboard(url=Location(search="?vessel=LPA&tree=RIA_D1"))
    assert d.tree.startswith("L") and "not fed or drained by LPA" in d._url_alert.object


# --------------------------------------------------------------------------- ready for a class


def test_several_pins_with_differences_on_the_cards(dash):
    try:
        dash.scenario = "nominal"
        dash._pin_button.clicks += 1
        dash.scenario = "rarefaction"
        dash._pin_button.clicks += 1
        dash.scenario = "stiff_arteries"
        dash._pin_button.clicks += 1
        dash.scenario = "distal_remodelling"
        dash._pin_button.clicks += 1  # a fourth: the oldest goes
        assert [p["key"] for p in dash.pins] == ["rarefaction", "stiff_arteries",
                                                 "distal_remodelling"]
        assert len(dash._figs["pressure"].pinned.data["xs"]) == 9  # 3 pins x 3 locations
        assert len(set(dash._figs["pressure"].pinned.data["dash"])) == 3
        now = dash.readout().mean
        (_, rare), *_ = dash.pin_readouts()
        text = dash._readout_pane.object
        assert f"pin 1 (Microvascular rarefaction): {rare.mean:.1f}" in text
        assert f"(now {now - rare.mean:+.1f})" in text
        assert "pin 3: Distal remodelling" in dash._legend_pane.object
    finally:
        dash._unpin_button.clicks += 1
        dash.scenario = "nominal"
    assert dash.pins == [] and len(dash._figs["pressure"].pinned.data["xs"]) == 0


def test_ph_thresholds_and_plain_names_on_the_page(dash):
    text = dash._readout_pane.object
    assert "PH if &gt; 20 mmHg" in text and "&gt; 2 WU" in text
    assert "2022 ESC/ERS guidelines" in text and "Haemodynamic class: no PH" in text
    try:
        dash.scenario = "rarefaction"
        assert "Haemodynamic class: pre-capillary PH" in dash._readout_pane.object
        assert "ro-mpap ro-high" in dash._readout_pane.object
    finally:
        dash.scenario = "nominal"
    for name in (*NAMES, "cardiac_output", "la_mean_pressure"):
        assert st.PLAIN_NAMES[name] in dash.__panel__().select(pn.pane.HTML)[0].object or any(
            st.PLAIN_NAMES[name] in p.object for p in dash.__panel__().select(pn.pane.HTML)
            if isinstance(p.object, str)), name
    for key in ("network", "pressure", "flow", "wss", "wave", "distal"):
        assert "What am I looking at?" in dash._help_panes[key].object


def test_guided_tour_sets_each_view(dash):
    steps = dash.tour_steps()
    assert 5 <= len(steps) <= 7
    assert len(steps) == (7 if dash.boundary_live else 5)
    try:
        for i, step in enumerate(steps):
            shown = dash.tour(i)
            assert shown is step and dash.scenario == step.view["scenario"]
            assert dash_module.escape(step.title) in dash._tour_text.object
            if step.pin:
                assert [p["key"] for p in dash.pins] == ["nominal"]
        assert dash._tour_next.disabled and dash.tour(len(steps)) is None
        # step 4's claim: the tree inputs carry much of the MPA pressure's variance, the
        # stiffnesses almost none
        dash.tour(3)
        total = dict(zip(dash._sobol.source.data["name"], dash._sobol.source.data["total"],
                         strict=True))
        assert total["alpha"] + total["beta"] + total["r_min"] > 0.5
        assert max(total["K_A"], total["K_ST"], total["K_V"]) < 0.05
    finally:
        dash._unpin_button.clicks += 1
        dash.param.update(scenario="nominal", vessel="MPA", location="proximal",
                          sensitivity="pressure")


def test_a_page_that_left_gives_up_its_queued_solve_at_once(caplog):
    # Bokeh destroys a closed page's session seconds later; the waiting job sees the
    # session's last connection go and cancels its solve within 0.05 s
    gate = threading.Event()
    queue = thread_queue(workers=1, pending=3)
    blocker = queue.submit(gate.wait, 30)
    d = Dashboard(queue=queue, solver=fake_solver)
    session = SimpleNamespace(connection_count=1)
    d._session_ctx = SimpleNamespace(session=session)

    async def run():
        task = asyncio.create_task(d._verify())
        await asyncio.sleep(0.6)
        future = d._job["future"]
        assert not future.cancelled() and queue.pending == 2  # the page is still there
        session.connection_count = 0  # its browser tab closed
        t0 = time.perf_counter()
        await asyncio.wait_for(task, 1.0)
        assert time.perf_counter() - t0 < 0.25
        return future

    try:
        with caplog.at_level("INFO", logger="app"):
            future = run_async(run)
    finally:
        gate.set()
    blocker.result(timeout=5)
    assert future.cancelled() and queue.pending == 0 and d._job is None
    assert "session closed: queued solve cancelled" in caplog.text
    d._session_destroyed(None)  # later, Bokeh frees the session: nothing more to do
    assert caplog.text.count("session closed") == 1


def test_bokeh_session_contexts_count_their_connections():
    # _page_gone reads the served session through its context, Bokeh's public property
    from bokeh.document import Document
    from bokeh.server.contexts import BokehSessionContext
    from bokeh.server.session import ServerSession

    ctx = BokehSessionContext("id", None, Document())
    assert ctx.session is None  # not yet served: Dashboard._page_gone says False
    assert isinstance(ServerSession.connection_count, property)


def test_a_closed_session_cancels_its_queued_solve():
    gate = threading.Event()
    queue = thread_queue(workers=1, pending=3)
    blocker = queue.submit(gate.wait, 30)
    d = Dashboard(queue=queue, solver=fake_solver)

    async def run():
        task = asyncio.create_task(d._verify())
        await asyncio.sleep(0.6)
        future = d._job["future"]
        assert queue.pending == 2
        d._session_destroyed(None)  # the browser tab closed
        await asyncio.wait_for(task, 5)
        return future

    try:
        future = run_async(run)
    finally:
        gate.set()
    blocker.result(timeout=5)
    assert future.cancelled() and queue.pending == 0 and d._job is None
