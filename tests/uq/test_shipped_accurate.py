"""The shipped accurate surrogates: their held-out report, the prior sweep, fresh solver runs.

Each shipped surrogate is multi-fidelity (the linear model plus a PCE of solver - linear) and
carries its direct POD + PCE (prior statistics, sampling). The metadata's claims are checked
for completeness and against the goals; a few new prior points (a seed used by no ensemble)
are solved here with the full model and compared with the shipped surrogate: mean PA
pressure within 5 %, every group within its goal, and the solver inside the 90 % band at
the calibrated rate.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from model.params import bounds
from model.records import sample_record
from model.settings import resolve
from model.solver import simulate
from model.uq.accurate import GOALS
from model.uq.multifidelity import MultiFidelitySurrogate
from model.uq.surrogate import load_surrogate, surrogate_dir

#: The shipped accurate surrogates: eight inputs per preset, and ten (cardiac output and mean
#: left-atrial pressure as inputs too).
PRESETS = ("corrected", "reference", "boundary-corrected", "boundary-reference")
GROUPS = ("pressure", "flow", "wss", "cs", "fcw", "fdw", "bcw", "bdw", "distal_pressure",
          "distal_flow", "distal_wss", "distal_cs")


@pytest.fixture(scope="module", params=PRESETS)
def shipped(request):
    return request.param, load_surrogate(request.param)


def test_shipped_surrogates_are_multifidelity(shipped):
    preset, sur = shipped
    assert isinstance(sur, MultiFidelitySurrogate)
    spec = sur.metadata["low_fidelity"]
    assert spec["model"] == "linear" and spec["preset"] == preset.removeprefix("boundary-")
    assert sur.metadata["kind"] == "multifidelity-delta"


def test_multifidelity_meets_every_goal_on_the_held_out_test_set(shipped):
    preset, sur = shipped
    meta = json.loads((surrogate_dir(preset) / "multifidelity" / "metadata.json").read_text())
    direct = json.loads((surrogate_dir(preset) / "metadata.json").read_text())
    test = meta["test"]
    assert test["n_test"] >= 200 and meta["n_train"] >= 500
    # the same held-out runs as the direct surrogate's report: comparable figures
    assert meta["designs"]["test"] == direct["designs"]["test"]
    assert meta["designs"]["test"]["seed"] != meta["designs"]["training"]["seed"]
    for g in GROUPS:
        m = test["groups"][g]
        goal_a, goal_b = GOALS[g]
        assert m["a"] <= goal_a, (g, m["a"])
        assert goal_b is None or m["b"] <= goal_b, (g, m["b"])
        # and far better than the direct surrogate where that one misses
        assert m["a"] <= max(direct["test"]["groups"][g]["a"], goal_a)
    assert test["mpap"]["worst_relative"] <= 0.05
    assert 0.85 <= test["coverage90_all"] <= 0.97
    sweep = meta["prior_sweep"]
    assert sweep["n"] >= 4000 and sweep["below_zero"] == 0 and sweep["below_la"] == 0


def test_metadata_reports_the_held_out_test_set(shipped):
    preset, sur = shipped
    sur = sur.direct
    meta = json.loads((surrogate_dir(preset) / "metadata.json").read_text())
    assert meta["kind"] == "accurate" and meta["preset"] == preset.removeprefix("boundary-")
    assert meta.get("inputs", list(meta["bounds"])) == list(sur.names) == list(meta["bounds"])
    test = meta["test"]
    assert test["n_test"] >= 200 and meta["n_train"] >= 2000
    assert meta["designs"]["test"]["seed"] != meta["designs"]["training"]["seed"]
    for g in GROUPS:
        m = test["groups"][g]
        assert {"a", "b", "worst_point_b", "coverage90"} <= set(m), g
    # the goals each surrogate meets (the rest are stated in the README with learning curves)
    if preset == "corrected":
        assert test["groups"]["pressure"]["a"] <= 0.03
        assert test["groups"]["pressure"]["b"] <= 0.02
        assert test["mpap"]["worst_relative"] <= 0.05
    elif preset == "boundary-corrected":  # over the prior with the boundary inputs
        assert len(sur.names) == 10
        assert test["groups"]["pressure"]["a"] <= 0.035
        assert test["groups"]["pressure"]["b"] <= 0.02
        assert test["mpap"]["worst_relative"] <= 0.05
        assert test["groups"]["distal_flow"]["a"] <= 0.07
    elif preset == "boundary-reference":
        # the direct fit on 2029 runs misses (pressure (a) 0.112 and distal pressure 0.032
        # measured): the multi-fidelity one above is what the dashboard and predict() use
        assert len(sur.names) == 10
        assert test["groups"]["pressure"]["a"] <= 0.12
        assert test["groups"]["distal_pressure"]["a"] <= 0.035
    else:
        assert test["groups"]["pressure"]["a"] <= 0.06 and test["groups"]["cs"]["a"] <= 0.06
    if preset != "boundary-reference":
        assert test["groups"]["distal_pressure"]["a"] <= 0.03
    assert test["groups"]["distal_pressure"]["b"] <= 0.02
    assert 0.85 <= test["coverage90_all"] <= 0.97
    sweep = meta["prior_sweep"]
    assert sweep["n"] >= 4000 and sweep["below_zero"] == 0
    # one of 4096 prior points of the direct boundary-reference fit has its mean PA pressure
    # below the left-atrial side (none of the multi-fidelity one's, tested above)
    assert sweep["below_la"] <= (1 if preset == "boundary-reference" else 0)
    assert not any("/work/" in str(v) or "/home/" in str(v) for v in meta.values())


def test_fresh_solver_runs_lie_in_the_band(shipped):
    preset, sur = shipped
    settings = resolve(preset.removeprefix("boundary-"))
    rng = np.random.default_rng(20261215)  # no ensemble uses this seed
    box = sur.bounds  # the eight parameters, and the boundary inputs of a ten-input one
    assert list(box)[:8] == list(bounds())
    inside, mpap_err, rel = [], [], {g: [] for g in GROUPS}
    for _ in range(3):
        point = {k: float(lo + (hi - lo) * rng.random()) for k, (lo, hi) in box.items()}
        solution = simulate(point, settings=settings)
        record = sample_record(solution, solution.params, settings)
        pred = sur.predict(point, error=True)
        for g in GROUPS:
            e = pred[g] - record[g]
            inside.append(np.abs(e) <= pred.error[g])
            rel[g].append(float(np.sqrt(np.mean(e**2) / np.mean(record[g].astype(float)**2))))
        k = sur.index("vessel", "MPA")
        mpap_err.append(abs(pred["pressure"][k, 0].mean() / record["pressure"][k, 0].mean() - 1))
    assert max(mpap_err) <= 0.05
    assert np.mean(np.concatenate([c.ravel() for c in inside])) >= 0.8
    # RMS error / RMS value at each run (the goal (b) <= 2 % is over all runs): pressure
    # within 4 % (worst held-out run 3.6 %, reference), flow, stretch and the distal flow
    # and stretch within 10 % (worst held-out runs 7.9 %, 4.4 %, 2.4 %, 4.0 %, reference)
    for g in ("pressure", "distal_pressure"):
        assert max(rel[g]) <= 0.04, (g, rel[g])
    for g in ("flow", "cs", "distal_flow", "distal_cs"):
        assert max(rel[g]) <= 0.10, (g, rel[g])


def test_prediction_with_error_is_fast(shipped):
    _, sur = shipped
    for s, limit in ((sur.direct, 0.05), (sur, 0.25)):  # generous: benchmarked for the goals
        s.predict(s.nominal(), error=True)
        start = time.perf_counter()
        for _ in range(5):
            s.predict(s.nominal(), error=True)
        assert (time.perf_counter() - start) / 5 < limit


def test_readme_states_the_measured_accuracy(shipped):
    """The README's accuracy table is the one generated from the shipped metadata."""
    from pathlib import Path

    from model.uq.accurate import accuracy_markdown

    preset, sur = shipped
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert accuracy_markdown(sur.metadata) in readme, preset
    # the direct surrogates' tables, beside them in the docs
    direct = (Path(__file__).resolve().parents[2] / "docs" / "surrogates"
              / "direct.md").read_text()
    assert accuracy_markdown(sur.direct.metadata) in direct, preset
