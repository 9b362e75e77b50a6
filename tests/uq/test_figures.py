"""The study figures (model.uq.figures): files, images, and the numbers behind the bars."""

from __future__ import annotations

import re

import numpy as np
import pytest

from model import io
from model.uq import figures as F
from model.uq.surrogate import load_surrogate

DEGREES = (2, 3, 4)
SIZES = (100, 500, 1000, 1900)
VESSELS = ("MPA", "LIV", "LSV", "RIV", "RSV")


@pytest.fixture(scope="module")
def sur():
    return load_surrogate("paper-reference")


@pytest.fixture(scope="module")
def network():
    return io.load_network()


def synthetic_errors() -> dict:
    """errors[degree][n_train][quantity][vessel]: decreasing in degree and size."""
    return {d: {n: {q: {v: 10.0 ** (1 - d) * (1000 / n) * (1 + 0.1 * i) * (1 + j)
                        for i, v in enumerate(VESSELS)}
                    for j, q in enumerate(F.PROXIMAL_GROUPS)}
                for n in SIZES}
            for d in DEGREES}


def nominal_realisation(sur) -> dict:
    out = sur.predict(sur.nominal())
    return {"time": np.asarray(sur.layout["flow"]["coords"]["time"]), "flow": out["flow"],
            "params": sur.nominal()}


@pytest.fixture(scope="module")
def rendered(sur, network, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    paths = F.render_figures(sur, synthetic_errors(), nominal_realisation(sur), out,
                             network=network, dpi=90)
    return out, paths


def test_render_writes_all_eighteen_files(rendered):
    out, paths = rendered
    names = [f"fig{k:02d}" for k in range(2, 11)]
    expected = {out / f"{n}.{ext}" for n in names for ext in ("png", "html")}
    assert set(paths) == expected
    assert len(paths) == 18
    assert all(p.is_file() and p.stat().st_size > 0 for p in paths)


def test_pngs_are_images_of_sensible_size(rendered):
    from PIL import Image

    out, _ = rendered
    for k in range(2, 11):
        path = out / f"fig{k:02d}.png"
        with Image.open(path) as im:
            im.verify()
        with Image.open(path) as im:
            w, h = im.size
            pixels = np.asarray(im.convert("L"), dtype=float)
        assert im.format == "PNG"
        assert 400 <= w <= 4000 and 250 <= h <= 4000, (path.name, w, h)
        assert pixels.std() > 5, f"{path.name} looks blank"


def test_html_holds_inline_bokeh(rendered):
    out, _ = rendered
    for k in range(2, 11):
        text = (out / f"fig{k:02d}.html").read_text(encoding="utf-8")
        assert f"<title>fig{k:02d}</title>" in text
        assert 'type="application/json"' in text and '"name":"Figure"' in text
        assert "Bokeh.embed" in text
        assert 'src="https://cdn.bokeh.org' not in text  # inline resources: works offline


def _time(sur) -> np.ndarray:
    return np.asarray(sur.layout["pressure"]["coords"]["time"], dtype=float)


def test_fig6_medians_match_independent_generalized_indices(sur, network):
    arteries = [n for n, v in zip(network.names, network.is_vein) if not v]
    idx = [list(network.names).index(v) for v in arteries]
    # independently: the exact per-output PCE at mid-vessel, eq. 30 over time
    pce = sur.pce("pressure", location="mid")
    g = pce.generalized("pressure", axis="time", coordinate=_time(sur))
    total = np.asarray(g.total)[:, idx]
    first = np.asarray(g.first)[:, idx]
    s = F.proximal_index_summary(sur, "pressure", arteries, "mid")
    np.testing.assert_allclose(s.total_median, np.median(total, axis=1), rtol=1e-12)
    np.testing.assert_allclose(s.first_median, np.median(first, axis=1), rtol=1e-12)
    np.testing.assert_allclose(s.total_min, total.min(axis=1), rtol=1e-12)
    np.testing.assert_allclose(s.total_max, total.max(axis=1), rtol=1e-12)
    assert s.items == tuple(arteries) and len(arteries) == 15

    # and the bars drawn in panel (a) are those medians
    lay = F.fig6(sur, network=network)
    panel = list(lay)[0]
    rects = panel.get(0).dframe()
    tot = rects[rects["order"] == "total"]
    np.testing.assert_allclose(tot["y1"].to_numpy(), np.median(total, axis=1), rtol=1e-12)
    assert list(tot["parameter"]) == list(sur.names)


def test_cs_bars_use_ordinary_indices_and_veins(sur, network):
    veins = [n for n, v in zip(network.names, network.is_vein) if v]
    first, total = sur.sobol("cs", location="mid")
    idx = [list(network.names).index(v) for v in veins]
    s = F.proximal_index_summary(sur, "cs", veins, "mid")
    np.testing.assert_allclose(s.total_median, np.median(total[:, idx], axis=1))
    assert len(veins) == 12


def test_distal_summary_is_over_the_eight_trees(sur):
    s = F.distal_index_summary(sur, "distal_wss", "arterial", "beta")
    g = sur.generalized("distal_wss", axis="point")
    tot = np.asarray(g.total)[:, :, 0, 1]  # (8 params, 8 trees), arterial, beta
    assert tot.shape == (8, 8)
    np.testing.assert_allclose(s.total_median, np.median(tot, axis=1))


def test_comparison_rows_agree_with_mean_and_sd(sur, network):
    rows = F.comparison_rows(sur, network=network)
    by = {r["quantity"]: r for r in rows}
    assert all({"quantity", "ours", "paper"} <= set(r) for r in rows)
    vein = np.asarray(network.is_vein)
    mid = 1
    cs_mean = np.asarray(sur.mean["cs"])[:, mid]
    cs_sd = np.asarray(sur.sd["cs"])[:, mid]
    art = by["Proximal arterial CS, mean (range over arteries)"]
    assert art["value"] == pytest.approx((cs_mean[~vein].min(), cs_mean[~vein].max()))
    for row in rows:  # the displayed numbers are the values behind them, rounded
        value = row["value"]
        if isinstance(value, tuple) and len(value) == 2 and not isinstance(value[0], str):
            shown = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", row["ours"])]
            lo, hi = (value if not isinstance(value[0], tuple)
                      else (min(value[0][0], value[1][0]), max(value[0][1], value[1][1])))
            assert min(shown) == pytest.approx(lo, rel=5e-3, abs=0.05), row
            assert max(shown) == pytest.approx(hi, rel=5e-3, abs=0.05), row
    assert by["Proximal venous CS, sd"]["value"] == pytest.approx(
        (cs_sd[vein].min(), cs_sd[vein].max()))
    p_sd = np.asarray(sur.sd["pressure"])[~vein, mid]
    assert by["Proximal arterial pressure sd, time-max (range over arteries)"]["value"] == \
        pytest.approx((p_sd.max(axis=1).min(), p_sd.max(axis=1).max()))
    trees = list(sur.layout["distal_wss"]["coords"]["tree"])
    wss = np.asarray(sur.mean["distal_wss"])
    beta = by["Distal arterial WSS at the capillary end, β pathway"]
    assert beta["value"] == pytest.approx((wss[:, 0, 1, -1].min(), wss[:, 0, 1, -1].max()))
    assert len(trees) == 8
    cs = np.asarray(sur.mean["distal_cs"])
    root, cap = by["Distal venous CS, root → capillary (α and β)"]["value"]
    assert root == pytest.approx((cs[:, 1, :, -1].min(), cs[:, 1, :, -1].max()))
    assert cap == pytest.approx((cs[:, 1, :, 0].min(), cs[:, 1, :, 0].max()))
    ranking = by["Ranking by total index, proximal venous CS"]["value"]
    assert sorted(ranking) == sorted(sur.names)
    first, total = sur.sobol("cs", location="mid")
    assert ranking[0] == sur.names[int(np.argmax(np.median(total[:, vein], axis=1)))]


def _two_humped(t: np.ndarray) -> np.ndarray:
    """Venous flow with S1 (0.18 s), S2 (0.33 s), D (0.62 s) and an A reversal (0.80 s)."""
    def bump(c, w, a):
        return a * np.exp(-0.5 * ((t - c) / w) ** 2)
    return (bump(0.18, 0.04, 60) + bump(0.33, 0.05, 70) + bump(0.62, 0.05, 35)
            - bump(0.80, 0.025, 15))


def test_venous_flow_peaks_finds_s1_s2_d_a():
    t = np.linspace(0.0, 0.85, 128)
    peaks = F.venous_flow_peaks(t, _two_humped(t), ejection_end=0.42)
    assert list(peaks) == ["S1", "S2", "D", "A"]
    for lab, expect in (("S1", 0.18), ("S2", 0.33), ("D", 0.62), ("A", 0.80)):
        assert peaks[lab][0] == pytest.approx(expect, abs=0.015)
    assert peaks["A"][1] < 0
    one = F.venous_flow_peaks(t, np.exp(-0.5 * ((t - 0.3) / 0.07) ** 2))
    assert list(one) == ["S"]
    assert F.venous_flow_peaks(t, np.zeros_like(t)) == {}


def test_select_realisation_prefers_s1_s2(network):
    t = np.linspace(0.0, 0.85, 128)
    flow = np.zeros((3, 27, 3, 128))
    mpa = 300 * np.clip(np.sin(np.pi * t / 0.4), 0, None) * (t < 0.4)
    single = 150 * np.exp(-0.5 * ((t - 0.3) / 0.07) ** 2)
    flow[:, 0] = mpa
    flow[:, 15:19] = single
    flow[1, 15:19] = _two_humped(t)
    X = np.arange(24, dtype=float).reshape(3, 8)
    names = ["K_A", "K_ST", "K_V", "alpha", "beta", "lrr_A", "lrr_V", "r_min"]
    r = F.select_realisation(X, {"flow": flow}, names, t, network=network)
    assert r["index"] == 1
    assert r["params"]["K_ST"] == 9.0
    lay = F.fig10(r, network=network)
    assert len(lay) == 5


def test_validation_errors_of_an_exact_surrogate_are_tiny(sur, network):
    rng = np.random.default_rng(7)
    lo = np.array([b[0] for b in sur.bounds.values()])
    hi = np.array([b[1] for b in sur.bounds.values()])
    X = lo + (hi - lo) * rng.random((70, 8))
    # data that are exactly of degree 2 in the inputs: the prior mean of each output plus
    # random linear terms and one interaction
    u = 2.0 * (X - lo) / (hi - lo) - 1.0
    rec = {}
    for q in F.PROXIMAL_GROUPS:
        mean = np.asarray(sur.mean[q])
        lin = rng.normal(size=(8, *mean.shape))
        inter = rng.normal(size=mean.shape)
        rec[q] = (mean[None] + np.tensordot(u, lin, axes=1)
                  + (u[:, 0] * u[:, 3])[(...,) + (None,) * mean.ndim] * inter[None])
    train = {q: v[:55] for q, v in rec.items()}
    val = {q: v[55:] for q, v in rec.items()}
    errors = F.validation_errors(X[:55], train, X[55:], val, degrees=(1, 2), sizes=(30, 55),
                                 network=network)
    # degree 1 (9 terms) at 30 and 55 runs; degree 2 (45 terms) only at 55
    assert sorted(errors) == [1, 2]
    assert sorted(errors[1]) == [30, 55] and sorted(errors[2]) == [55]
    assert set(errors[2][55]) == set(F.PROXIMAL_GROUPS)
    assert set(errors[2][55]["pressure"]) == set(VESSELS)
    # the data are a degree-2 PCE: degree 2 reproduces them, degree 1 does not
    p2 = errors[2][55]["pressure"]["MPA"]
    p1 = errors[1][55]["pressure"]["MPA"]
    assert p2 < 1e-3 * p1
    lay = F.fig2(errors)
    assert len(lay) == 4


def test_builders_accept_other_locations_and_trees(sur, network):
    lay = F.fig3(sur, location="proximal")
    assert len(lay) == 9
    mean, _ = F._select(sur, "pressure", vessel="LPA", location="proximal")
    panel = list(lay)[1]  # (b) LPA pressure
    np.testing.assert_allclose(panel.get(1).dimension_values(1), mean)
    lay = F.fig8(sur, "LSA_D2", log_flow=True)
    assert len(lay) == 8
    assert F.build_figures(sur, None, None, network=network).keys() == {
        f"fig{k:02d}" for k in range(3, 10)}


def test_parameter_vocabulary_covers_the_surrogate(sur):
    for table in (F.PARAMETER_LABELS, F.PARAMETER_TEX, F.PARAMETER_COLOURS):
        assert set(table) == set(sur.names)
    assert len(set(F.PARAMETER_COLOURS.values())) == len(sur.names)
    for table in (F.PARAMETER_LABELS, F.PARAMETER_TEX):  # labels tell the parameters apart
        assert len(set(table.values())) == len(sur.names)
    from matplotlib.mathtext import MathTextParser

    parser = MathTextParser("path")
    for tex in F.PARAMETER_TEX.values():  # every PNG label is valid mathtext
        parser.parse(tex)


def _spread(panel):
    """(x, lower edge, upper edge) of the first band of an overlay panel."""
    sp = panel.get(0)
    x = sp.dimension_values(0)
    y = sp.dimension_values(1)
    return x, y - sp.dimension_values(2), y + sp.dimension_values(3)


def test_quantile_bands_are_the_prior_quantiles_and_keep_the_sign(sur):
    from scipy.stats import qmc

    lay = F.fig5(sur, zoom=None)
    panel = list(lay)[0]  # (a) MPA: FCW first
    _, lo, hi = _spread(panel)
    # independently: the surrogate at 1024 scrambled-Sobol' prior points, clipped to the
    # FCW's sign (>= 0), 5 and 95 % quantiles
    lower = np.array([b[0] for b in sur.bounds.values()])
    upper = np.array([b[1] for b in sur.bounds.values()])
    x = lower + (upper - lower) * qmc.Sobol(8, scramble=True, seed=20261215).random(1024)
    mpa = sur.index("vessel", "MPA")
    y = np.maximum(sur.predict(x, check=False, groups=["fcw"])["fcw"][:, mpa, 1], 0.0)
    np.testing.assert_allclose(lo, np.quantile(y, 0.05, axis=0) / 1e3, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(hi, np.quantile(y, 0.95, axis=0) / 1e3, rtol=1e-6, atol=1e-9)
    # the FCW is never negative; mean - 1 sd is, which is why quantiles are the default
    mean, sd = F._select(sur, "fcw", vessel="MPA", location="mid")
    assert lo.min() >= 0 and (mean - sd).min() < 0
    assert np.all(lo <= hi)
    assert "5–95 % prior quantiles" in lay.opts.get(backend="bokeh").kwargs["title"]
    sd_lay = F.fig5(sur, zoom=None, band="sd")
    _, lo_sd, _ = _spread(list(sd_lay)[0])
    np.testing.assert_allclose(lo_sd, (mean - sd) / 1e3, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="band"):
        F.fig3(sur, band="iqr")


def test_fig8_distance_axis_is_the_nominal_trees_pathway(sur, network):
    from model.params import nominal, validate
    from model.settings import preset
    from model.structured_tree import node_admittances
    from model.uq.analysis import pathway_distance

    p = validate(dict(nominal()))
    r0 = float(network.radius[list(network.names).index("RIA_D1")])
    tree = node_admittances(r0, p, preset("reference"), n_samples=64, store="pathways")
    for c, name in enumerate(("alpha", "beta")):
        radius = tree.nodes.radius[tree.nodes.pathway(name)]
        # root to the inlet of the last node (the first below r_min)
        length_a = float(np.sum(p.lrr_A * radius[:-1]))
        length_v = float(np.sum(p.lrr_V * radius[:-1]))
        art, ven = pathway_distance("RIA_D1", name, network)
        assert art[0] == 0 and art[-1] == pytest.approx(length_a, rel=1e-12)
        assert ven[0] == 0 and ven[-1] == pytest.approx(length_v, rel=1e-12)
        assert np.all(np.diff(art) > 0) and np.all(np.diff(ven) > 0)
        lay = F.fig8(sur, network=network)
        x_art, _, _ = _spread(list(lay)[c])  # row 0: pressure, column c: pathway
        np.testing.assert_allclose(x_art, art)
    flow_panel = list(F.fig8(sur, network=network))[2]
    assert flow_panel.opts.get(backend="bokeh").kwargs["logy"]


def test_fig9_pointwise_cs_bars(sur):
    lay = F.fig9(sur, cs="pointwise")
    panel = list(lay)[4 * 2 + 3]  # (c) venous alpha, CS
    rects = panel.get(0).dframe()
    tot = rects[rects["order"] == "total"]["y1"].to_numpy()
    _, total = sur.sobol("distal_cs", side="venous", pathway="alpha")
    np.testing.assert_allclose(tot, np.median(np.asarray(total)[:, :, -1], axis=1),
                               rtol=1e-12)
    # the reference's venous CS is set by K_V at the vein root (the paper's finding)
    assert sur.names[int(np.argmax(tot))] == "K_V"


def test_fig10_title_says_whether_s1_s2_were_found(sur, network):
    r = nominal_realisation(sur)
    title = F.fig10({**r, "n_veins_s1_s2": 0, "n_searched": 12}, network=network).opts.get(
        backend="bokeh").kwargs["title"]
    assert title.startswith("Fig. 10  No realisation shows S1 and S2 in any of 12 runs")
    title = F.fig10({**r, "n_veins_s1_s2": 3, "n_searched": 12}, network=network).opts.get(
        backend="bokeh").kwargs["title"]
    assert "S1 and S2 in 3 of the 4 large veins" in title
