"""The "Fit to measurements" panel without a browser: reading uploads and typed values, the
background fit through the shared queue, and what the panel shows."""

import html
import json
import urllib.parse

import numpy as np
import pytest
from panel.io.location import Location
from test_dashboard import run_async  # a sibling test module

from app import dashboard as dash_module
from app import fit
from app.dashboard import Dashboard
from app.verify import SolverQueue
from model.params import NAMES


def thread_queue(workers=1, pending=2):
    from concurrent.futures import ThreadPoolExecutor

    return SolverQueue(workers, pending, executor_factory=lambda n: ThreadPoolExecutor(n))


def run_long(coroutine_function, timeout=600):
    """:func:`run_async` with room for a whole fit on a busy machine."""
    return run_async(coroutine_function, timeout=timeout, must_finish=True)

CSV_HEADER = "time_in_cycle_s,vessel_name,location,pressure_mmHg\n"


def _csv(n=32, vessel="MPA"):
    t = (np.arange(n) + 1) * 0.85 / n
    return (CSV_HEADER + "".join(f"{x:.6f},{vessel},proximal,{20 + 5 * np.sin(7 * x):.4f}\n"
                                 for x in t)).encode()


# ------------------------------------------------------------------ reading what is given


def test_uploaded_csv_and_json_are_read_with_the_calibrate_reader():
    m = fit.measurements_from_upload("mpa.csv", _csv())
    (s,) = m.series
    assert (s.group, s.vessel, s.location, s.values.size) == ("pressure", "MPA", "proximal", 32)
    assert m.source == "mpa.csv"
    m = fit.measurements_from_upload("rhc.json", json.dumps(
        {"MPA": {"systolic_mmHg": 30, "diastolic_mmHg": 11, "mean_mmHg": 18}}).encode())
    assert m.series[0].stats == ("max", "min", "mean")
    assert m.series[0].values.tolist() == [30, 11, 18]


@pytest.mark.parametrize("name, content, message", [
    ("data.txt", b"1,2,3", "give a .csv"),
    ("data.csv", b"", "empty"),
    ("data.csv", b"\xff\xfe\x00bad", "not UTF-8"),
    ("rhc.json", b"{not json", "not valid JSON"),
    ("rhc.json", json.dumps({"MPA": {"mean_mmHg": 18}, "pulse": 70}).encode(),
     "unknown key.*pulse"),
    ("mpa.csv", _csv(vessel="XPA"), "unknown vessel 'XPA'"),
    ("mpa.csv", CSV_HEADER.encode() + b"0.1,MPA,proximal,nan\n", "not finite"),
])
def test_bad_uploads_are_refused_naming_the_problem_and_the_file(name, content, message):
    with pytest.raises(fit.FitInputError, match=message) as info:
        fit.measurements_from_upload(name, content)
    text = str(info.value)
    assert name in text and "pulmo-fit-" not in text  # the upload's name, not a temp path


def test_typed_pressures_are_checked():
    m = fit.measurements_from_values(25, 10, 16)
    assert m.series[0].stats == ("max", "min", "mean") and m.series[0].values.tolist() == [
        25, 10, 16]
    assert fit.measurements_from_values(None, None, 16).series[0].stats == ("mean",)
    for args, message in [((None, None, None), "at least one"), ((10, 25, None), "not above"),
                          ((25, 10, 30), "not between"), (("abc", 10, 16), "not a number"),
                          ((float("nan"), 10, 16), "outside"), ((900, 10, 16), "outside")]:
        with pytest.raises(fit.FitInputError, match=message):
            fit.measurements_from_values(*args)


# ------------------------------------------------------------------ the panel


@pytest.fixture(scope="module")
def fitted():
    """One real fit of typed catheter pressures through the dashboard's queue (a short MCMC:
    the panel's logic, not the posterior's convergence, is tested here)."""
    loc = Location()
    d = Dashboard(queue=thread_queue(), fit_seconds=3, url=loc)
    d._fit_inputs["systolic"].value = 25.0
    d._fit_inputs["diastolic"].value = 10.0
    d._fit_inputs["mean"].value = 16.0
    shown = []
    real_show = d._show_fit
    d._show_fit = lambda answer, final: (shown.append((answer["stage"], final)),
                                         real_show(answer, final))
    run_long(d._fit_values)
    return d, loc, shown


def test_fit_shows_the_first_answer_then_the_posterior(fitted):
    d, _loc, shown = fitted
    assert shown == [("laplace", False), ("posterior", True)]
    answer = d.fit_answer
    assert answer["stage"] == "posterior"
    assert set(NAMES) <= set(answer["parameters"])
    # the interval plot: one row per input, quantiles ordered inside the prior range
    data = d._fit_intervals.source.data
    assert data["name"] == list(d._sur.names)
    f05, f50, f95, fmap = (np.array(data[k]) for k in ("f05", "f50", "f95", "f_map"))
    assert np.all((-1e-9 <= f05) & (f05 <= f50) & (f50 <= f95) & (f95 <= 1 + 1e-9))
    assert np.all((-1e-9 <= fmap) & (fmap <= 1 + 1e-9))
    # the predictive plot: the three typed values, the MAP and the band around it
    pred = d._fit_predictive
    assert pred.data.data["y"] == [25.0, 10.0, 16.0]
    assert len(pred.map.data["y"]) == 3 and len(pred.band.data["lo"]) == 3
    assert np.all(np.array(pred.band.data["lo"]) <= np.array(pred.band.data["hi"]))
    # the MAP fits three values with eight inputs: within the 1 mmHg noise
    assert np.max(np.abs(np.array(pred.map.data["y"]) - [25, 10, 16])) < 2.0
    # verdicts: three numbers cannot determine eight inputs
    verdicts = d._fit_verdicts.object
    assert "practically non-identifiable" in verdicts and "R-hat" in verdicts
    assert "Full solver at the MAP vs data: pressure RMS" in verdicts
    assert not d._fit_map_button.disabled and d._fit_job is None


def test_set_the_sliders_to_the_map_and_the_link_holds_it(fitted):
    d, loc, _shown = fitted
    d._fit_set_map()
    fitted_map = d.fit_answer["map"]
    for name in NAMES:
        assert getattr(d, name) == pytest.approx(fitted_map[name])
    query = dict(urllib.parse.parse_qsl(loc.search.lstrip("?")))
    for name in NAMES:
        assert float(query[name]) == pytest.approx(fitted_map[name], rel=1e-3)


XSS = ["<script>alert(1)</script>", "<img src=x onerror=alert(1)>"]


@pytest.mark.parametrize("payload", XSS)
def test_upload_names_and_contents_are_shown_escaped(payload):
    d = Dashboard(queue=thread_queue())
    d._fit_file.filename = f"{payload}.json"
    d._fit_file.value = json.dumps({payload: {"mean_mmHg": 18}}).encode()
    text = d._fit_status.object
    assert "Cannot fit this file" in text and "unknown key" in text
    assert dash_module.escape(payload) in text  # the key, as plain text
    assert "<script" not in text and "<img" not in text
    assert payload in html.unescape(text)
    assert d._fit_job is None and d.fit_answer is None


def test_typed_garbage_is_an_error_not_a_crash():
    d = Dashboard(queue=thread_queue())
    d._fit_inputs["systolic"].value = 10.0
    d._fit_inputs["diastolic"].value = 20.0
    run_long(d._fit_values)
    assert "not above diastolic" in d._fit_status.object and d._fit_job is None


def test_a_full_queue_refuses_the_fit_politely():
    from concurrent.futures import Future

    q = thread_queue(1, 1)
    blocker = Future()
    q.submit(blocker.result)  # the one accepted run, waiting forever
    d = Dashboard(queue=q)
    try:
        out = run_long(lambda: d.fit(fit.measurements_from_values(25, 10, 16)))
        assert out is None and "busy" in d._fit_status.object and d._fit_job is None
    finally:
        blocker.set_result(None)
