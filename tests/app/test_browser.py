"""UI tests in Chromium: the served dashboard redraws, picks, verifies and keeps its URL.

One server (``python -m app``) serves the whole module; each test opens a fresh page, i.e. a
new session. Plot contents are read from the Bokeh models in the page (sources and titles by
name, see ``app.views``), because plots are drawn on a canvas. Screenshots go to
``test-results/``.
"""

import re
import urllib.parse
import urllib.request

import pytest

pytestmark = pytest.mark.browser

VIEWPORT = {"width": 1600, "height": 1000}

# JavaScript helpers: find a Bokeh model by name in the page's documents.
_FIND = """(name) => { for (const d of Bokeh.documents) { const m = d.get_model_by_name(name);
    if (m) return m; } return null; }"""
READY = f"""() => {{ if (!window.Bokeh || !Bokeh.documents.length) return false;
    const m = ({_FIND})('cds-pressure-current'); return !!m && m.data.xs.length > 0; }}"""

#: Curve order in the multi-line sources of the plots (see app.views.CurveFigure).
CURVES = {"proximal": 0, "mid": 1, "distal": 2, "alpha": 0, "beta": 1}


def column(page, source: str, curve: str) -> list[float]:
    """The y values of one curve of a plot layer ([] while the layer is empty)."""
    return page.evaluate(f"([s, i]) => {{ const ys = ({_FIND})(s).data.ys;"
                         " return ys.length > i ? Array.from(ys[i]) : []; }",
                         [source, CURVES[curve]])


def title(page, fig: str) -> str:
    return page.evaluate(f"(f) => ({_FIND})(f).title.text", fig)


def open_app(page, url: str):
    page.set_viewport_size(VIEWPORT)
    page.goto(url)
    page.wait_for_function(READY, timeout=90_000)
    return page


def text_of(locator) -> str:
    """Text of a Panel pane (its content lives in the element's shadow root)."""
    return locator.evaluate("el => (el.shadowRoot || el).textContent")


def query(page) -> dict[str, str]:
    return dict(urllib.parse.parse_qsl(urllib.parse.urlparse(page.url).query))


def test_slider_moves_redraw_plots_and_readout(page, app_url, shot):
    open_app(page, app_url)
    page.get_by_text("Pulmonary hemodynamics explorer").wait_for()
    shot(page, "dashboard")
    before = column(page, "cds-pressure-current", "proximal")
    distal_before = column(page, "cds-distal_pressure-current", "alpha")
    readout = page.locator(".ro-mpap .val").inner_text()
    handle = page.locator(".slider-alpha .noUi-handle")
    handle.focus()
    for _ in range(3):
        handle.press("ArrowLeft")
    page.wait_for_function(
        f"(v) => Array.from(({_FIND})('cds-pressure-current').data.ys[0])[40] != v",
        arg=before[40], timeout=10_000)
    assert column(page, "cds-pressure-current", "proximal") != before
    assert column(page, "cds-distal_pressure-current", "alpha") != distal_before
    page.wait_for_function("(v) => document.location.search.includes('alpha=0.824')",
                           arg=None, timeout=10_000)
    assert page.locator(".ro-mpap .val").inner_text() != readout
    assert page.locator(".scenario-select select").input_value() == "Custom (edited)"
    shot(page, "after-slider-move")


def test_style_sheet_guard_skips_only_unchanged_rewrites(page, app_url):
    # app.paint: Bokeh's inline style sheets skip a rewrite of the same text (which forced
    # a style recalculation at each paint), and of a renderer's box moved by less than half
    # a pixel on every side; they take any other
    open_app(page, app_url)
    # the guard's module loads after the first plots
    page.wait_for_function("() => Bokeh.require('core/dom').InlineStyleSheet.prototype"
                           ".__unchanged_guard === true", timeout=30_000)
    result = page.evaluate("""() => {
        const C = Bokeh.require("core/dom").InlineStyleSheet;
        const sheet = new C(":host { left: 1px; }");
        const node = sheet.el.firstChild;
        sheet.replace(":host { left: 1px; }");
        const kept = sheet.el.firstChild === node;  // no write: the same text node
        sheet.replace(":host { left: 1.2px; }");  // not a renderer's box: written
        const small = sheet.css.trim();
        const box = (l, t, w, h) => `\n  :host {\n    position: absolute;\n    left: ${l}px;` +
            `\n    top: ${t}px;\n    width: ${w}px;\n    height: ${h}px;\n  }\n  `;
        const b = new C(box(60, 33.409147, 221, 168.181222));
        const texts = [];
        for (const args of [[60, 33.438832, 221, 168.129766],  // under half a pixel: kept
                            [60.49, 33.0, 221.3, 168.6],  // each side under half: kept
                            [60, 33.909147, 221, 168.181222],  // top by half a pixel
                            [60, 33.909147, 221, 168.181222],
                            [60, 33.909147, 221, 168.2]]) {
            b.replace(box(...args));
            texts.push(b.css);
        }
        const other = new C(":host { position: relative; width: 100px; height: 20px; }");
        other.replace(":host { position: relative; width: 100.2px; height: 20px; }");
        return {kept, small, texts, first: box(60, 33.409147, 221, 168.181222),
                moved: box(60, 33.909147, 221, 168.181222), other: other.css}; }""")
    assert result["kept"] is True
    assert result["small"] == ":host { left: 1.2px; }"
    first, moved = result["first"], result["moved"]
    assert result["texts"] == [first, first, moved, moved, moved]
    assert result["other"] == ":host { position: relative; width: 100.2px; height: 20px; }"


def test_plot_font_size_is_read_once_per_plot_and_again_after_a_resize(page, app_url):
    # app.paint: a plot's base font size (a getComputedStyle read at every tick label, which
    # forced a style recalculation after the previous plot's paint) is kept per plot view,
    # and read afresh after a window resize
    open_app(page, app_url)
    page.wait_for_function("() => Bokeh.require('models/plots/plot_canvas').PlotView"
                           ".prototype.__font_size_cache === true", timeout=30_000)
    result = page.evaluate(f"""() => {{
        const view = Bokeh.index.find_one(({_FIND})('fig-pressure'));
        const real = window.getComputedStyle;
        let reads = 0;
        window.getComputedStyle = function (el, ...rest) {{
            if (el === view.el) reads += 1;
            return real.call(window, el, ...rest); }};
        try {{
            const first = view.base_font_size;
            const again = [view.base_font_size, view.base_font_size];
            const before = reads;
            window.dispatchEvent(new Event("resize"));
            const after = view.base_font_size;
            const expected = parseFloat(real.call(window, view.el).fontSize);
            return {{first, again, before, after, reads, expected}};
        }} finally {{ window.getComputedStyle = real; }} }}""")
    assert result["first"] == result["expected"] == result["after"] > 0
    assert result["again"] == [result["first"]] * 2
    assert result["before"] == 0  # kept since the plots' first paint
    assert result["reads"] == 1  # one fresh read after the resize


def test_visual_css_look_ups_are_skipped_only_where_they_find_nothing(page, app_url):
    # app.paint: the visual properties' CSS look-ups return "" at once. The page defines no
    # --bk-* visual variable: the original look-up, run for a full repaint of every plot,
    # finds none either.
    open_app(page, app_url)
    page.wait_for_function("() => Bokeh.require('core/visuals/visual').VisualProperties"
                           ".prototype.__no_css_visuals === true", timeout=30_000)
    result = page.evaluate("""() => new Promise((resolve) => {
        const proto = Bokeh.require("core/visuals/visual").VisualProperties.prototype;
        const PlotView = Bokeh.require("models/plots/plot_canvas").PlotView;
        const skip = proto._get_css_value;
        const found = {};
        let calls = 0;
        proto._get_css_value = function (name) {
            const value = proto.__original_get_css_value.call(this, name);
            calls += 1;
            if (value !== "") found[this.css_prefix + name] = value;
            return value; };
        const plots = [...Bokeh.index.query((v) => v instanceof PlotView)];
        const repaint = (then) => {
            for (const view of plots) view.request_repaint();
            requestAnimationFrame(() => requestAnimationFrame(then)); };
        repaint(() => {
            const first = {calls, found: {...found}};
            // a variable set on the page is found by the original look-up (the check works)
            const root = document.documentElement.style;
            root.setProperty("--bk-background-fill-color", "rgb(1, 2, 3)");
            repaint(() => {
                root.removeProperty("--bk-background-fill-color");
                proto._get_css_value = skip;
                resolve({plots: plots.length, first, found,
                         fast: skip.call({}, "background-fill-color")}); }); }); })""")
    assert result["plots"] >= 8
    assert result["first"]["calls"] > 500  # every visual of every plot looked its values up
    assert result["first"]["found"] == {}
    assert result["found"] == {"--bk-background-fill-color": "rgb(1, 2, 3)"}
    assert result["fast"] == ""


def test_vessel_pick_on_schematic_and_dropdown(page, app_url, shot):
    open_app(page, app_url)
    network = "Bokeh.index.find_one((" + _FIND + ")('fig-network'))"
    page.wait_for_function(f"() => !!{network}", timeout=10_000)
    page.evaluate(f"() => {network}.el.scrollIntoView({{block: 'center'}})")
    page.wait_for_timeout(300)
    # click the LPA segment: data coordinates -> page pixels through the plot's scales
    xy = page.evaluate(f"""() => {{
        const src = ({_FIND})('cds-network-segments'); const i = src.data.name.indexOf('LPA');
        const view = Bokeh.index.find_one(({_FIND})('fig-network'));
        const box = view.el.getBoundingClientRect();
        return [box.left + view.frame.x_scale.compute(src.data.xm[i]),
                box.top + view.frame.y_scale.compute(src.data.ym[i])]; }}""")
    page.mouse.click(*xy)
    page.wait_for_function(f"() => ({_FIND})('fig-pressure').title.text === 'Pressure at LPA'",
                           timeout=10_000)
    assert page.locator(".vessel-select select").input_value() == "LPA"
    page.wait_for_function("() => document.location.search.includes('vessel=LPA')",
                           timeout=10_000)  # written once the view rests (0.4 s)
    # the dropdown fallback; a vein takes the tree along with it
    page.locator(".vessel-select select").select_option("LSV")
    page.wait_for_function(f"() => ({_FIND})('fig-flow').title.text === 'Flow at LSV'",
                           timeout=10_000)
    assert title(page, "fig-wss") == "Wall shear stress at LSV"
    assert page.locator(".tree-select select").input_value() == "LSA_D1 → LSV_D1"
    page.wait_for_function("() => document.location.search.includes('tree=LSA_D1')",
                           timeout=10_000)
    shot(page, "vessel-LSV")


def test_url_round_trip(page, app_url, context):
    link = app_url + "?K_A=900000&beta=0.62&vessel=RIA&tree=RIA_D2"
    open_app(page, link)
    assert title(page, "fig-pressure") == "Pressure at RIA"
    assert page.locator(".tree-select select").input_value() == "RIA_D2 → RIV_D2"
    page.get_by_text("9.000e5").first.wait_for()
    page.wait_for_function("() => document.location.search.includes('K_ST=')", timeout=10_000)
    state = query(page)
    assert float(state["K_A"]) == 900000.0 and float(state["beta"]) == 0.62
    assert state["vessel"] == "RIA" and state["scenario"] == "custom"
    assert set(state) >= {"K_A", "K_ST", "K_V", "alpha", "beta", "lrr_A", "lrr_V", "r_min",
                          "model", "scenario", "vessel", "tree"}
    # the written link reproduces the same view in a new page
    pressure = column(page, "cds-pressure-current", "mid")
    other = context.new_page()
    open_app(other, page.url)
    assert title(other, "fig-pressure") == "Pressure at RIA"
    assert column(other, "cds-pressure-current", "mid") == pytest.approx(pressure, rel=1e-9)
    assert query(other) == state
    other.close()


def test_bad_url_values_are_reported_not_fatal(page, app_url, shot):
    open_app(page, app_url + "?K_A=abc&alpha=5&vessel=AORTA&model=nonsense&r_min=nan")
    alert = page.locator(".url-alert")
    alert.get_by_text("could not be used").wait_for()
    text = text_of(alert)
    assert "K_A = 'abc' is not a number" in text
    assert re.search(r"alpha = 5 is outside .* clamped to 0\.92", text)
    assert "Unknown vessel 'AORTA'" in text and "Unknown model 'nonsense'" in text
    assert "r_min = 'nan' is not a number" in text
    state = query(page)
    assert float(state["alpha"]) == 0.92 and float(state["K_A"]) == 700000.0
    assert state["vessel"] == "MPA"
    assert len(column(page, "cds-pressure-current", "proximal")) == 128
    shot(page, "bad-url")


def test_verify_runs_the_solver_and_reports_rms(page, app_url, shot):
    open_app(page, app_url)
    page.get_by_role("button", name="Verify with the full solver").click()
    # the solve runs for seconds, so Cancel stays up long enough to be seen; the wait is
    # long because on a loaded CI machine (both cores busy with other tests) Cancel once
    # did not show within 10 s (a failure shows the server's log, see conftest)
    page.get_by_role("button", name="Cancel").wait_for(timeout=60_000)
    # the page stays responsive while the solver runs in its own process
    page.locator(".vessel-select select").select_option("RPA")
    page.wait_for_function(f"() => ({_FIND})('fig-pressure').title.text === 'Pressure at RPA'",
                           timeout=10_000)
    result = page.locator(".verify-result")
    result.get_by_text("RMS").first.wait_for(timeout=240_000)
    text = text_of(result)
    assert re.search(r"pressure RMS error [0-9.e+-]+ mmHg \([0-9.e+-]+ %\)", text), text
    assert "flow RMS error" in text and "WSS RMS error" in text
    assert len(column(page, "cds-pressure-solver", "proximal")) == 128
    assert len(column(page, "cds-distal_flow-solver", "beta")) == 100
    shot(page, "verified")


#: Script-injection payloads a shared link might carry (tags, event handlers, javascript:
#: URLs, Markdown links, attribute break-outs).
XSS_PAYLOADS = [
    "<script>alert(1)</script>",
    "<img src=x onerror=alert(1)>",
    "<svg onload=alert(1)>",
    '"><iframe src="javascript:alert(1)"></iframe>',
    "javascript:alert(1)",
    "[click](javascript:alert(1))",
    "<a href=javascript:alert(1)>x</a>",
]

# Elements anywhere in the page, shadow roots included, that a payload could have made.
_INJECTED = """() => { const found = [];
  const walk = (root) => { for (const el of root.querySelectorAll('*')) {
      const tag = el.tagName.toLowerCase();
      if (['iframe', 'svg', 'img'].includes(tag) && (el.getAttribute('src') === 'x'
          || (el.getAttribute('src') || '').startsWith('javascript') || el.hasAttribute('onload')))
        found.push(el.outerHTML);
      if (tag === 'a' && (el.getAttribute('href') || '').startsWith('javascript')) found.push(el.outerHTML);
      if (tag === 'script' && (el.textContent || '').includes('alert(1)')) found.push(el.outerHTML);
      for (const a of el.getAttributeNames()) if (a.startsWith('on') && (el.getAttribute(a) || '').includes('alert'))
        found.push(el.outerHTML);
      if (el.shadowRoot) walk(el.shadowRoot); } };
  walk(document); return found; }"""


#: Fields of a link whose value is user text the app reports when it cannot use it.
_TEXT_FIELDS = ("vessel", "model", "alpha", "tree", "scenario", "location", "sensitivity",
                "pins")


def _payload_links(where: str) -> list[list[str]]:
    """Payloads per page load: every payload in at least one load.

    As values, each load puts one payload in every field of :data:`_TEXT_FIELDS` (the
    second load shifts them), so each payload is read as two different fields' values. As
    keys, at most four per load (the notice names up to five unknown keys).
    """
    n = len(XSS_PAYLOADS)
    if where == "value":
        return [[XSS_PAYLOADS[(j + shift) % n] for j in range(len(_TEXT_FIELDS))]
                for shift in (0, 4)]
    return [XSS_PAYLOADS[:4], XSS_PAYLOADS[4:]]


@pytest.mark.parametrize("where", ["value", "key"])
def test_link_payloads_never_run_or_render_as_markup(page, app_url, where):
    dialogs = []
    page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
    loads = _payload_links(where)
    assert {p for load in loads for p in load} == set(XSS_PAYLOADS)
    for payloads in loads:
        quoted = [urllib.parse.quote(p, safe="") for p in payloads]
        fields = (zip(_TEXT_FIELDS, quoted) if where == "value"
                  else [(q, "1") for q in quoted] + [("K_A", "8e5")])
        open_app(page, app_url + "?" + "&".join(f"{k}={v}" for k, v in fields))
        alert = page.locator(".url-alert")
        alert.get_by_text("could not be used").wait_for()
        text = text_of(alert)
        for payload in payloads:
            assert payload[:20] in text, payload  # shown literally, as text
        tags = alert.evaluate("el => Array.from((el.shadowRoot || el).querySelectorAll("
                              "'.notice *')).map(e => e.tagName.toLowerCase())")
        assert set(tags) <= {"b", "ul", "li"}, (payloads, tags)
        assert page.evaluate(_INJECTED) == [], payloads
        page.wait_for_timeout(200)
    assert dialogs == []


def test_long_numbers_and_repeated_keys_in_a_link_are_reported(page, app_url):
    digits = "1" * 5000
    with urllib.request.urlopen(app_url + f"?K_A={digits}", timeout=60) as resp:
        assert resp.status == 200
    open_app(page, app_url + f"?K_A={digits}&alpha=0.85&alpha=0.9")
    alert = page.locator(".url-alert")
    alert.get_by_text("could not be used").wait_for()
    text = text_of(alert)
    assert "The value of 'K_A' is too long (5000 characters" in text
    assert "'alpha' is given 2 times; the first value '0.85' is used." in text
    assert digits[:100] not in text
    page.wait_for_function("() => document.location.search.includes('alpha=0.85')",
                           timeout=10_000)
    assert float(query(page)["K_A"]) == 700000.0


def test_error_band_and_readout_error_are_shown(page, app_url, shot):
    open_app(page, app_url)
    band = page.evaluate(f"() => ({_FIND})('cds-pressure-error').data.xs.length")
    assert band == 3  # one band per location around the current curves
    ys = page.evaluate(f"() => Array.from(({_FIND})('cds-pressure-error').data.ys[0])")
    mid = column(page, "cds-pressure-current", "proximal")
    n = len(mid)
    assert all(lo < y < hi for lo, y, hi in zip(ys[:n], mid, ys[n:][::-1], strict=True))
    mpap = page.locator(".ro-mpap")
    assert re.search(r"\d+\.\d ± \d+\.\d", text_of(mpap)), text_of(mpap)
    page.get_by_text("Surrogate accuracy on held-out solver runs").click()
    page.get_by_text("Measured on").first.wait_for(timeout=10_000)
    shot(page, "error-band")


# --------------------------------------------------------------------------- any screen

#: Page widths checked (desktop, laptop, tablet landscape, tablet portrait, phone). [px]
WIDTHS = (1920, 1280, 1024, 800, 390)
#: Narrowest plot allowed at any width (a phone's screen less the card margins). [px]
MIN_PLOT_WIDTH = 280
PLOTS = ("fig-network", "fig-pressure", "fig-flow", "fig-wss", "fig-wave", "fig-sobol",
         "fig-distal_pressure", "fig-distal_flow", "fig-distal_wss", "fig-distal_cs")

_GEOMETRY = f"""(names) => {{
  const out = {{page: document.documentElement.scrollWidth, view: window.innerWidth,
               plots: {{}}}};
  for (const n of names) {{
    const m = ({_FIND})(n); const v = m && Bokeh.index.find_one(m);
    if (!v) continue;
    const r = v.el.getBoundingClientRect();
    out.plots[n] = [r.left, r.right, r.width]; }}
  return out; }}"""


@pytest.mark.parametrize("width", WIDTHS)
def test_layout_fits_the_screen(page, app_url, shot, width):
    page.set_viewport_size({"width": width, "height": 900})
    page.goto(app_url)
    page.wait_for_function(READY, timeout=90_000)
    page.wait_for_timeout(800)  # let the flex layout settle
    geo = page.evaluate(_GEOMETRY, list(PLOTS))
    shot(page, f"layout-{width}")
    assert geo["page"] <= geo["view"] + 1, f"sideways scroll at {width} px: {geo['page']}"
    assert set(geo["plots"]) == set(PLOTS)
    for name, (left, right, w) in geo["plots"].items():
        assert w >= MIN_PLOT_WIDTH, (width, name, w)
        assert left >= -1 and right <= geo["view"] + 1, (width, name, left, right)


# --------------------------------------------------------------------------- state you can trust


def test_back_and_forward_restore_the_view(page, app_url):
    open_app(page, app_url)
    select = page.locator(".vessel-select select")
    select.select_option("LPA")
    page.wait_for_function("() => document.location.search.includes('vessel=LPA')",
                           timeout=10_000)
    page.get_by_role("button", name="CS", exact=True).click()
    page.wait_for_function("() => document.location.search.includes('sensitivity=cs')",
                           timeout=10_000)
    select.select_option("RSV")
    page.wait_for_function("() => document.location.search.includes('vessel=RSV')",
                           timeout=10_000)
    page.go_back()
    page.wait_for_function(f"() => ({_FIND})('fig-pressure').title.text === 'Pressure at LPA'",
                           timeout=10_000)
    assert page.locator(".vessel-select select").input_value() == "LPA"
    assert "sensitivity=cs" in page.url
    page.go_back()
    page.wait_for_function(f"() => ({_FIND})('fig-sobol').title.text.includes('pressure')",
                           timeout=10_000)
    page.go_forward()
    page.go_forward()
    page.wait_for_function(f"() => ({_FIND})('fig-pressure').title.text === 'Pressure at RSV'",
                           timeout=10_000)
    assert "vessel=RSV" in page.url and "tree=RSA_D1" in page.url


def test_bad_link_notice_goes_away_on_the_next_change(page, app_url):
    open_app(page, app_url + "?vessel=AORTA")
    alert = page.locator(".url-alert")
    alert.get_by_text("could not be used").wait_for()
    page.locator(".vessel-select select").select_option("RPA")
    alert.wait_for(state="hidden", timeout=10_000)


# --------------------------------------------------------------------------- boundary inputs


def test_boundary_sliders_in_the_browser(page, app_url):
    open_app(page, app_url)
    co = page.locator(".slider-cardiac_output")
    co.get_by_text("Cardiac output [L/min]").wait_for()
    page.locator(".slider-la_mean_pressure").get_by_text("Left-atrial (wedge) pressure").wait_for()
    live = page.evaluate("() => !!document.querySelector('.slider-cardiac_output')") and \
        "Fixed at" not in text_of(page.locator(".boundary-note"))
    before = page.locator(".ro-co .val").inner_text()
    if live:  # a ten-input surrogate: the slider moves the prediction and the readout
        handle = co.locator(".noUi-handle")
        handle.focus()
        for _ in range(4):
            handle.press("ArrowLeft")
        page.wait_for_function("(v) => document.location.search.includes('cardiac_output=6.6')",
                               arg=None, timeout=10_000)
        assert page.locator(".ro-co .val").inner_text() != before
    else:  # an 8-input surrogate: fixed, said in plain words
        assert "Fixed at 6.86 L/min and 5.9 mmHg" in text_of(page.locator(".boundary-note"))
        assert before.startswith("6.86")


def _fit_map_value(page, name: str) -> float:
    """The MAP of ``name`` as the fit panel's table shows it (4 significant digits)."""
    rows = page.locator(".fit-table").evaluate(
        "el => Array.from((el.shadowRoot || el).querySelectorAll('tr')).map("
        "r => Array.from(r.children).map(c => c.textContent))")
    row = next(r for r in rows if r[0] == name)
    return float(row[1].replace(",", ""))


def test_fit_panel_fits_an_upload_and_sets_the_sliders_to_the_map(page, app_url, shot,
                                                                   tmp_path):
    import json

    dialogs = []
    page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
    open_app(page, app_url)
    upload = page.locator(".fit-file input[type=file]")
    # a bad file first: a clear error, shown as text, and nothing runs
    bad = tmp_path / "<img src=x onerror=alert(1)>.json"
    bad.write_text(json.dumps({"MPA": {"mean_mmHg": 18}, "<script>alert(1)</script>": 1}))
    upload.set_input_files(str(bad))
    status = page.locator(".fit-status")
    status.get_by_text("Cannot fit this file").wait_for(timeout=20_000)
    assert "unknown key" in text_of(status) and "<script>alert(1)</script>" in text_of(status)
    assert page.evaluate(_INJECTED) == []
    # a catheter summary: the first answer (MAP + marginals) comes within seconds
    good = tmp_path / "rhc.json"
    good.write_text(json.dumps({"MPA": {"systolic_mmHg": 26, "diastolic_mmHg": 9,
                                        "mean_mmHg": 15}}))
    upload.set_input_files(str(good))
    page.locator(".fit-table").get_by_text("MAP").first.wait_for(timeout=120_000)
    assert len(page.evaluate(f"() => ({_FIND})('cds-fit-intervals').data.name")) == 8
    assert page.evaluate(f"() => Array.from(({_FIND})('cds-fit-data').data.y)") == [26, 9, 15]
    fitted = {name: _fit_map_value(page, name) for name in ("K_A", "alpha", "r_min")}
    page.get_by_role("button", name="Set the sliders to the MAP").click()
    page.wait_for_function(
        "(v) => Math.abs(parseFloat(new URLSearchParams(document.location.search).get('K_A'))"
        " / v - 1) < 2e-3", arg=fitted["K_A"], timeout=10_000)
    q = query(page)
    for name, value in fitted.items():
        assert float(q[name]) == pytest.approx(value, rel=2e-3), name
    assert page.locator(".scenario-select select").input_value() == "Custom (edited)"
    # then the posterior: verdicts and the solver's check of the MAP
    page.locator(".fit-verdicts").get_by_text("R-hat").first.wait_for(timeout=300_000)
    verdicts = text_of(page.locator(".fit-verdicts"))
    assert "non-identifiable" in verdicts and "Full solver at the MAP vs data" in verdicts
    assert len(page.evaluate(f"() => Array.from(({_FIND})('cds-fit-band').data.lo)")) == 3
    shot(page, "fit")
    assert dialogs == []


def test_fit_panel_fits_typed_pressures(page, app_url):
    open_app(page, app_url)
    for key, value in (("systolic", "24"), ("diastolic", "8"), ("mean", "14")):
        box = page.locator(f".fit-{key} input")
        box.fill(value)
        box.press("Enter")
    page.get_by_role("button", name="Fit typed pressures").click()
    page.locator(".fit-table").get_by_text("MAP").first.wait_for(timeout=120_000)
    assert page.evaluate(f"() => Array.from(({_FIND})('cds-fit-data').data.y)") == [24, 8, 14]


def test_two_server_processes_serve_sessions_and_stop_together(page, served_app):
    # ``python -m app --procs 2`` (a classroom on both cores): pages open and redraw
    # whichever process their connection lands on, and stopping the server stops them all
    import psutil
    from conftest import stop_server

    url, proc = served_app("app-server-procs.log", procs=2)
    server = psutil.Process(proc.pid)
    children = [c for c in server.children() if "python" in c.name().lower()]
    assert len(children) >= 2, [c.cmdline() for c in children]
    for _ in range(3):  # fresh sessions, each on one of the processes
        open_app(page, url)
        before = column(page, "cds-pressure-current", "proximal")
        handle = page.locator(".slider-K_A .noUi-handle")
        handle.focus()
        handle.press("ArrowRight")
        page.wait_for_function(
            f"(v) => Array.from(({_FIND})('cds-pressure-current').data.ys[0])[40] != v",
            arg=before[40], timeout=20_000)
    stop_server(proc)
    gone, alive = psutil.wait_procs(children, timeout=20)
    assert not alive, [c.pid for c in alive]
