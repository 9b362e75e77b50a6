"""The dashboard's logic without widgets: scenarios, URL state, readouts, errors, export."""

import io
import math

import numpy as np
import pandas as pd
import pytest

from app import state as st
from app.views import network_schematic, profile_band_data, profile_data, profile_x, series_data
from model.io import load_network
from model.params import NAMES, PARAMETERS, bounds, nominal

#: The view's inputs: the eight parameters and the two boundary inputs.
BOUNDS = {**bounds(), **st.boundary_bounds()}
NOMINAL = {**nominal(), **st.boundary_nominal()}
NET = load_network("paper")
VESSELS = list(NET.names)
TREES = [NET.names[i] for i in NET.terminal_arteries]


def from_query(query, models=("reference",), **kw):
    return st.ViewState.from_query(query, nominal=NOMINAL, bounds=BOUNDS, models=models,
                                   vessels=VESSELS, trees=TREES, **kw)


# --------------------------------------------------------------------------- sliders


@pytest.mark.parametrize("spec", PARAMETERS, ids=lambda s: s.name)
def test_slider_step_lands_on_bounds_and_nominal(spec):
    step = st.slider_step(spec.lower, spec.upper, spec.nominal)
    n = (spec.upper - spec.lower) / step
    assert 50 <= round(n) <= 250 and n == pytest.approx(round(n))
    k = (spec.nominal - spec.lower) / step
    assert k == pytest.approx(round(k))
    mantissa = step / 10 ** math.floor(math.log10(step))
    assert round(mantissa, 6) in (1.0, 2.0, 2.5, 5.0)


def test_slider_step_values():
    assert st.slider_step(5.6e5, 1.04e6, 7.0e5) == 5000.0
    assert st.slider_step(0.80, 0.92, 0.83) == pytest.approx(0.002)
    assert st.slider_step(1e-3, 1e-2, 8.5e-3) == pytest.approx(1e-4)
    with pytest.raises(ValueError, match="empty"):
        st.slider_step(1.0, 1.0)


# --------------------------------------------------------------------------- scenarios


@pytest.mark.parametrize("key", list(st.SCENARIOS))
def test_scenarios_stay_inside_the_priors_and_are_recognised(key):
    scenario = st.SCENARIOS[key]
    point = scenario.apply(NOMINAL, BOUNDS)
    assert set(point) == set(NAMES) | set(st.BOUNDARY_LABELS)
    for name, value in point.items():
        lo, hi = BOUNDS[name]
        assert lo <= value <= hi
        assert value == (scenario.values.get(name, NOMINAL[name]))
    assert st.match_scenario(point, NOMINAL, BOUNDS) == key
    assert scenario.description.endswith(".") and len(scenario.description) > 40


def test_teaching_scenarios_change_what_they_say():
    rare = st.SCENARIOS["rarefaction"].values
    assert rare["alpha"] < NOMINAL["alpha"] and rare["beta"] < NOMINAL["beta"]
    assert st.SCENARIOS["distal_remodelling"].values["r_min"] > NOMINAL["r_min"]
    assert st.SCENARIOS["stiff_arteries"].values["K_A"] > NOMINAL["K_A"]


def test_edited_point_is_custom():
    point = dict(NOMINAL, K_A=8e5)
    assert st.match_scenario(point, NOMINAL, BOUNDS) == st.CUSTOM
    # slider round-off does not lose the match
    point = dict(NOMINAL, alpha=0.8300000000000001)
    assert st.match_scenario(point, NOMINAL, BOUNDS) == "nominal"


# --------------------------------------------------------------------------- URL


def test_query_round_trip():
    state = st.ViewState(dict(NOMINAL, K_A=9e5, beta=0.62), "reference", "custom", "RIA",
                         "RIA_D2")
    query = state.to_query()
    assert query["K_A"] == "900000.0" and query["beta"] == "0.62"
    back, messages = from_query(query)
    assert messages == []
    assert back == state


def test_empty_query_gives_defaults():
    state, messages = from_query({}, models=("corrected", "reference"), default_model="reference")
    assert messages == []
    assert state.params == NOMINAL and state.model == "reference"
    assert (state.scenario, state.vessel, state.tree) == ("nominal", "MPA", "RIA_D1")


def test_out_of_range_values_are_clamped_with_a_message():
    state, messages = from_query({"alpha": "5", "K_A": "-1e9", "r_min": "0.0098"})
    assert state.params["alpha"] == 0.92 and state.params["K_A"] == 5.6e5
    assert state.params["r_min"] == 0.0098
    assert len(messages) == 2
    k_a, alpha = messages  # in parameter order
    assert "alpha = 5 is outside the surrogate's range [0.8, 0.92]; clamped to 0.92." == alpha
    assert k_a == ("K_A = -1e9 dyn/cm² is outside the surrogate's range [5.6e5, 1.04e6]; "
                   "clamped to 5.6e5.")


@pytest.mark.parametrize("text", ["abc", "", "nan", "inf", "-inf", "1e999", "0x10"])
def test_malformed_values_are_ignored_with_a_message(text):
    state, messages = from_query({"K_V": text})
    assert state.params["K_V"] == NOMINAL["K_V"]
    assert len(messages) == 1 and "K_V" in messages[0] and "not a number" in messages[0]


def test_bad_selections_are_ignored_with_messages():
    state, messages = from_query({"vessel": "AORTA", "tree": "LIV", "model": "corrected",
                                  "scenario": "flu", "colour": "red"})
    assert (state.vessel, state.tree, state.model) == ("MPA", "RIA_D1", "reference")
    text = " ".join(messages)
    assert "Unknown vessel 'AORTA'" in text and "Unknown tree 'LIV'" in text
    assert "corrected surrogate is not available yet" in text
    assert "Unknown scenario 'flu'" in text and "colour" in text
    _, messages = from_query({"model": "bogus"})
    assert messages == ["Unknown model 'bogus' ignored (choose reference)."]


def test_scenario_in_query_then_explicit_values_win():
    state, messages = from_query({"scenario": "rarefaction"})
    assert messages == [] and state.scenario == "rarefaction"
    assert state.params["alpha"] == 0.81
    state, _ = from_query({"scenario": "rarefaction", "alpha": "0.85"})
    assert state.params["alpha"] == 0.85 and state.params["beta"] == 0.61
    assert state.scenario == st.CUSTOM


def test_no_models_is_an_error():
    with pytest.raises(ValueError, match="no surrogate"):
        from_query({}, models=())


# --------------------------------------------------------------------------- readouts


def synthetic_outputs():
    """A prediction-shaped record whose readout is known by hand."""
    t = np.arange(128) / 128
    pressure = np.full((27, 3, 128), 5.0)
    pressure[0, 0] = 15.0 + 10.0 * np.sin(2 * np.pi * t)  # 25/5 mmHg, mean 15
    pressure[NET.la_outlets, 0] = 5.0
    flow = np.zeros((27, 3, 128))
    flow[0, 0] = 100.0 + 50.0 * np.cos(2 * np.pi * t)  # mean 100 mL/s = 6 L/min
    wss = np.zeros((27, 3, 128))
    wss[2, 1] = 4.0 + np.sin(2 * np.pi * t)
    cs = np.arange(81.0).reshape(27, 3)
    return {"pressure": pressure, "flow": flow, "wss": wss, "cs": cs}


def test_readout_numbers():
    r = st.compute_readout(synthetic_outputs(), VESSELS, NET.la_outlets, vessel="RPA",
                           location="mid")
    assert r.systolic == pytest.approx(25.0) and r.diastolic == pytest.approx(5.0)
    assert r.mean == pytest.approx(15.0) and r.la_mean == pytest.approx(5.0)
    assert r.cardiac_output == pytest.approx(6.0)
    assert r.pvr_wood == pytest.approx(10.0 / 6.0)
    # 1 WU = 1333.22 dyn/cm^2 / (1000/60 mL/s) = 79.99 dyn s cm^-5
    assert st.dyn_s_cm5_per_wood() == pytest.approx(79.9932)
    assert r.pvr_dyn == pytest.approx(10.0 / 6.0 * 79.9932)
    assert r.cs == 7.0 and r.mean_wss == pytest.approx(4.0)
    assert (r.vessel, r.location) == ("RPA", "mid")


def test_readout_of_zero_flow_is_nan_not_an_error():
    out = synthetic_outputs()
    out["flow"][:] = 0.0
    r = st.compute_readout(out, VESSELS, NET.la_outlets)
    assert math.isnan(r.pvr_wood) and r.cardiac_output == 0.0


# --------------------------------------------------------------------------- errors


def test_rms_errors_and_text():
    rec = synthetic_outputs()
    pred = {k: v.copy() for k, v in rec.items()}
    pred["pressure"] = rec["pressure"] + 0.5
    pred["flow"] = rec["flow"].copy()
    pred["flow"][0, 0, :64] += 2.0  # 64 of 10368 entries off by 2
    errors = st.rms_errors(pred, rec)
    assert errors["pressure"].rms == pytest.approx(0.5)
    rms_p = np.sqrt(np.mean(rec["pressure"] ** 2))
    assert errors["pressure"].relative == pytest.approx(100 * 0.5 / rms_p)
    assert errors["flow"].rms == pytest.approx(2.0 * np.sqrt(64 / rec["flow"].size))
    assert errors["flow"].max_abs == pytest.approx(2.0)
    assert math.isnan(errors["wss"].relative) is False and errors["wss"].rms == 0.0
    text = st.format_errors(errors)
    assert text.startswith("pressure RMS error 0.5 mmHg (")
    assert "flow RMS error" in text and "WSS RMS error 0 dyn/cm²" in text
    with pytest.raises(ValueError, match="shape"):
        st.rms_errors({"pressure": np.zeros(3)}, {"pressure": np.zeros(4)}, ["pressure"])


# --------------------------------------------------------------------------- network


def test_vessel_trees():
    trees = st.vessel_trees(NET.names, NET.parent, NET.paired_vein)
    assert sorted(trees["MPA"]) == sorted(TREES)
    assert sorted(trees["LIA"]) == ["LIA_D1", "LIA_D2"]
    assert trees["RIA_D2"] == ["RIA_D2"]
    assert sorted(trees["LIV"]) == ["LIA_D1", "LIA_D2"]
    assert trees["RSV_D1"] == ["RSA_D1"]


def test_schematic_layout():
    lay = network_schematic(NET.names, NET.is_vein, NET.parent, NET.daughters, NET.paired_vein)
    seg = lay["segments"]
    assert seg["name"] == list(NET.names) and len(lay["beds"]["tree"]) == 8
    x0, x1 = np.array(seg["x0"]), np.array(seg["x1"])
    art = ~NET.is_vein
    assert np.all(x1[art] > x0[art]) and np.all(x1[~art] < x0[~art])  # veins drawn to the LA
    # every terminal artery ends at its bed, every paired vein starts there
    for tree, vein in zip(lay["beds"]["tree"], lay["beds"]["vein"], strict=True):
        i, j = NET.index(tree), NET.index(vein)
        assert seg["x1"][i] < lay["x_bed"] < seg["x1"][j]
        assert seg["ym"][i] == seg["ym"][j]
    # a parent sits between its daughters
    for p, (a, b) in enumerate(NET.daughters):
        if a >= 0:
            assert min(seg["ym"][a], seg["ym"][b]) <= seg["ym"][p] <= max(seg["ym"][a],
                                                                           seg["ym"][b])


# --------------------------------------------------------------------------- plot data


def test_profile_reads_artery_root_to_vein_root():
    out = {"distal_pressure": np.zeros((8, 2, 2, 50))}
    out["distal_pressure"][3, 0, 1] = np.linspace(30, 10, 50)   # arterial beta, root first
    out["distal_pressure"][3, 1, 1] = np.linspace(9, 6, 50)     # venous beta, smallest first
    data = profile_data(out, "distal_pressure", 3)
    assert data["x"][0] == 0.0 and data["x"][-1] == 2.0 and len(data["x"]) == 100
    assert np.all(np.diff(data["beta"]) <= 0) and data["beta"][0] == 30 and data["beta"][-1] == 6
    assert np.array_equal(profile_x(50)[49:51], [1.0, 1.0])  # the capillary bed at x = 1
    floor = profile_data({"f": np.full((1, 2, 2, 5), -1.0)}, "f", 0, floor=1e-6)
    assert np.all(floor["alpha"] == 1e-6)


def test_band_data():
    mean = {"distal_flow": np.full((8, 2, 2, 50), 2.0)}
    sd = {"distal_flow": np.full((8, 2, 2, 50), 3.0)}
    lin = profile_band_data(mean, sd, "distal_flow", 0)
    assert np.all(lin["alpha_lo"] == -1.0) and np.all(lin["alpha_hi"] == 5.0)
    log = profile_band_data(mean, sd, "distal_flow", 0, log=True)
    assert np.allclose(log["beta_lo"], 2.0 / 2.5) and np.all(log["beta_lo"] > 0)
    s = series_data({"pressure": np.arange(27 * 3 * 128.0).reshape(27, 3, 128)}, "pressure",
                    2, np.linspace(0, 1, 128))
    assert s["mid"][0] == (2 * 3 + 1) * 128


# --------------------------------------------------------------------------- export


def test_prediction_csv_holds_every_value():
    from model.uq.surrogate import record_output_layout

    layout = record_output_layout(NET)
    rng = np.random.default_rng(1)
    outputs = {g: rng.normal(size=spec["shape"]) for g, spec in layout.items()}
    text = st.prediction_csv(outputs, layout, {"model": "reference", "K_A": "7e5 dyn/cm^2"})
    assert text.startswith("# model: reference\n# K_A: 7e5 dyn/cm^2\n")
    table = pd.read_csv(io.StringIO(text), comment="#", keep_default_na=False,
                        na_values={"coordinate": [""]})
    assert len(table) == sum(v.size for v in outputs.values())
    assert list(table.columns) == ["quantity", "unit", "vessel", "location", "tree", "side",
                                   "pathway", "axis", "coordinate", "value"]
    row = table[(table.quantity == "flow") & (table.vessel == "RPA")
                & (table.location == "distal")].iloc[5]
    assert row.value == pytest.approx(outputs["flow"][2, 2, 5], rel=1e-6)
    assert row.axis == "time_s" and row.unit == "mL/s"
    assert float(row.coordinate) == pytest.approx(layout["flow"]["coords"]["time"][5])
    cs = table[table.quantity == "cs"]
    assert len(cs) == 81 and set(cs.axis) == {""}
    d = table[(table.quantity == "distal_wss") & (table.tree == "RSA_D2") & (table.side == "venous")
              & (table.pathway == "beta")]
    assert len(d) == 50 and d.value.iloc[-1] == pytest.approx(outputs["distal_wss"][7, 1, 1, -1],
                                                               rel=1e-6)


# --------------------------------------------------------------------------- query reader


def test_read_query_keeps_the_first_of_repeated_keys_and_says_so():
    query, messages = st.read_query("?alpha=0.85&vessel=RIA&alpha=0.9&alpha=0.88")
    assert query == {"alpha": "0.85", "vessel": "RIA"}
    assert messages == ["'alpha' is given 3 times; the first value '0.85' is used."]


def test_read_query_refuses_long_values_and_long_query_strings():
    digits = "1" * 5000
    query, messages = st.read_query(f"?K_A={digits}&beta=0.62")
    assert query == {"beta": "0.62"}
    assert len(messages) == 1 and "'K_A'" in messages[0] and "5000 characters" in messages[0]
    assert digits[:100] not in messages[0]  # a notice quotes at most a short prefix
    query, messages = st.read_query("?" + "&".join(f"k{i}=1" for i in range(3000)))
    assert query == {} and "too long" in messages[0]
    query, messages = st.read_query("?" + "&".join(f"k{i}=1" for i in range(60)))
    assert len(query) == st.MAX_FIELDS and "only the first 40" in messages[0]


def test_read_query_decodes_and_never_raises():
    query, messages = st.read_query("?vessel=%3Cscript%3E&x&=1&%ZZ=%E2%82")
    assert query["vessel"] == "<script>" and query["x"] == "" and query[""] == "1"
    assert "%ZZ" in query and messages == []
    assert st.read_query("") == ({}, []) and st.read_query("?") == ({}, [])


def test_query_notices_quote_user_text_shortened():
    payload = "<img src=x onerror=alert(1)>" * 3
    state, messages = from_query({"vessel": payload, payload: "1"})
    assert state.vessel == "MPA"
    assert all(len(m) < 200 for m in messages)
    assert any("Unknown vessel '<img src=x onerror=alert(1)><img…' (84 characters)" in m
               for m in messages)


# --------------------------------------------------------------------------- boundary inputs


def test_boundary_nominal_is_the_shipped_waveforms():
    b = st.boundary_nominal()
    assert b["cardiac_output"] == pytest.approx(6.861, abs=1e-3)
    assert b["la_mean_pressure"] == pytest.approx(5.895, abs=1e-3)
    assert st.boundary_bounds() == {"cardiac_output": (3.5, 8.5),
                                    "la_mean_pressure": (4.0, 22.0)}


def test_boundary_inputs_in_a_link_are_read_clamped_or_fixed():
    state, messages = from_query({"cardiac_output": "5", "la_mean_pressure": "30"})
    assert state.params["cardiac_output"] == 5.0 and state.params["la_mean_pressure"] == 22.0
    assert messages == ["la_mean_pressure = 30 mmHg is outside the surrogate's range [4, 22]; "
                        "clamped to 22."]
    # an 8-input surrogate cannot vary them: reported, the fixed value kept
    state, messages = from_query({"cardiac_output": "5"}, fixed=("cardiac_output",
                                                                  "la_mean_pressure"))
    assert state.params["cardiac_output"] == NOMINAL["cardiac_output"]
    assert messages == ["cardiac_output = 5 L/min cannot be varied with this surrogate (built "
                        "with fixed boundary conditions); kept 6.861 L/min."]
    # its own fixed value round-trips silently
    state, messages = from_query(state.to_query(), fixed=("cardiac_output",))
    assert messages == []


def test_pvr_follows_the_boundary_inputs():
    out = synthetic_outputs()  # mPAP 15, LAP 5, CO 6 in the outputs
    r = st.compute_readout(out, VESSELS, NET.la_outlets, cardiac_output=5.0, la_mean=10.0)
    assert (r.cardiac_output, r.la_mean) == (5.0, 10.0)
    assert r.pvr_wood == pytest.approx((15.0 - 10.0) / 5.0)
    errors = {k: np.ones_like(v) for k, v in out.items()}
    e = st.compute_readout_error(out, errors, VESSELS, NET.la_outlets, cardiac_output=5.0,
                                 la_exact=True)
    assert e.la_mean == 0.0 and e.pvr_wood == pytest.approx(1.0 / 5.0)


@pytest.mark.parametrize(("mpap", "pawp", "pvr", "expected"), [
    (20.0, 5.0, 3.0, "no PH"), (20.1, 15.0, 2.1, "pre-capillary PH"),
    (25.0, 15.1, 2.0, "isolated post-capillary PH"),
    (25.0, 16.0, 2.5, "combined post- and pre-capillary PH"),
    (22.0, 10.0, 1.5, "unclassified PH")])
def test_ph_classes_of_the_2022_guidelines(mpap, pawp, pvr, expected):
    assert st.classify_ph(mpap, pawp, pvr) == expected


def test_boundary_scenarios_need_the_boundary_inputs():
    assert {k for k, s in st.SCENARIOS.items() if s.needs_boundary} == {
        "exercise", "post_capillary", "combined"}
    assert set(st.scenarios_for(NAMES)) == set(st.SCENARIOS) - {"exercise", "post_capillary",
                                                                  "combined"}
    assert set(st.scenarios_for(list(NOMINAL))) == set(st.SCENARIOS)
    _, messages = from_query({"scenario": "exercise"}, scenarios=st.scenarios_for(NAMES))
    assert messages == ["The scenario 'Exercise (raised cardiac output)' needs a surrogate with "
                        "the boundary inputs; ignored."]


def test_claims_are_checked():
    s = st.SCENARIOS["post_capillary"]
    good = {"class": "isolated post-capillary PH", "d_mpap": 12.0}
    assert st.check_claims(s, good) == []
    bad = st.check_claims(s, {"class": "no PH", "d_mpap": 1.0})
    assert len(bad) == 2 and "shown: no PH" in bad[0]


# --------------------------------------------------------------------------- view state


def test_every_view_choice_round_trips_through_the_query():
    state = st.ViewState(dict(NOMINAL, cardiac_output=5.25, alpha=0.85), "reference", "custom",
                         "LSV", "LSA_D2", "distal", "cs", ("rarefaction", "K_A:900000.0"))
    query = state.to_query()
    assert query["location"] == "distal" and query["sensitivity"] == "cs"
    assert query["pins"] == "rarefaction,K_A:900000.0"
    back, messages = from_query(query, vessel_trees=st.vessel_trees(NET.names, NET.parent,
                                                                     NET.paired_vein))
    assert messages == [] and back == state


def test_a_vessel_in_a_link_picks_its_own_tree():
    trees = st.vessel_trees(NET.names, NET.parent, NET.paired_vein)
    state, messages = from_query({"vessel": "LPA"}, vessel_trees=trees)
    assert state.tree == trees["LPA"][0] and state.tree.startswith("L") and messages == []
    state, messages = from_query({"vessel": "LSV", "tree": "RIA_D1"}, vessel_trees=trees)
    assert state.tree in trees["LSV"] and state.tree == "LSA_D1"
    assert messages == ["The tree RIA_D1 is not fed or drained by LSV; showing LSA_D1."]
    state, _ = from_query({"vessel": "MPA", "tree": "LIA_D2"}, vessel_trees=trees)
    assert state.tree == "LIA_D2"  # the MPA feeds every tree


def test_pins_in_a_link():
    key = st.pin_key(dict(NOMINAL, K_A=9e5, cardiac_output=5.0), NOMINAL, BOUNDS)
    assert key == "K_A:900000.0;cardiac_output:5.0"
    assert st.pin_point(key, NOMINAL, BOUNDS) == dict(NOMINAL, K_A=9e5, cardiac_output=5.0)
    assert st.pin_key(NOMINAL, NOMINAL, BOUNDS) == "nominal"
    assert st.pin_label(key) == "K_A = 9e5, cardiac_output = 5"
    for bad in ("K_A:abc", "K_A:1e9", "colour:1", "nonsense", "K_A"):
        assert st.pin_point(bad, NOMINAL, BOUNDS) is None
    state, messages = from_query({"pins": "nominal,<b>x</b>,nominal,stiff_veins,"
                                          "rarefaction,distal_remodelling"})
    assert state.pins == ("nominal", "stiff_veins", "rarefaction")  # at most three, no repeats
    assert messages == ["Pin '<b>x</b>' could not be read; ignored."]
