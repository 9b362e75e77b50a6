"""The dashboard: widgets, layout and callbacks around the shipped PCE surrogates.

``Dashboard()`` is a :class:`panel.viewable.Viewer`: display it in a notebook, or serve it
(``python -m app``, ``panel serve app/serve.py``). Its ``param`` parameters mirror the eight
model parameters (:data:`model.params.PARAMETERS`) and the selections (surrogate, scenario,
vessel, tree, location, sensitivity quantity); widgets are built from them with
``from_param``. The logic without widgets lives in :mod:`app.state`, the figures in
:mod:`app.views`, the background solver in :mod:`app.verify`.

Update path of a slider move (measured by ``benchmarks/bench_app.py``): one surrogate
evaluation of every output group, then new arrays for the sources of the nine plots and the
readout text, sent to the browser in one batch (``pn.io.hold``).
"""

from __future__ import annotations

import asyncio
import collections
import functools
import html
import io
import logging
import time
import urllib.parse
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import panel as pn
import param
from bokeh.models import CustomJSTickFormatter

from model.boundary import BOUNDARY_NAMES, BOUNDARY_SPECS
from model.io import load_network
from model.labels import UNIT_DISPLAY
from model.params import NAMES, SPECS
from model.uq.surrogate import Surrogate, load_surrogate, surrogate_dir

from . import fit as fitting
from . import state as st
from . import views
from .evaluator import FastPredictor, prior_bands
from .history import BrowserHistory
from .paint import StyleSheetGuard
from .verify import QUEUE, QueueFull, SolverQueue, record_arrays, solve

__all__ = ["Dashboard", "available_models", "get_predictor", "get_surrogate"]

LOG = logging.getLogger(__name__)

TITLE = "Pulmonary hemodynamics explorer"

#: Delay between the last change and the URL update when served. [ms]
URL_DELAY_MS = 400


# --------------------------------------------------------------------------- shared data


def available_models() -> tuple[str, ...]:
    """Surrogate presets shipped now (``assets/surrogates/<preset>/metadata.json``)."""
    found = []
    for preset in st.MODELS:
        try:
            if (surrogate_dir(preset) / "metadata.json").exists():
                found.append(preset)
        except FileNotFoundError:
            continue
    return tuple(found)


@functools.lru_cache(maxsize=4)
def get_surrogate(preset: str) -> Surrogate:
    """The shipped surrogate of a preset, loaded once per process (read-only, shared)."""
    sur = load_surrogate(preset)
    sur.mean, sur.sd  # noqa: B018 -- compute the prior statistics once, up front
    return sur


@functools.lru_cache(maxsize=4)
def get_predictor(preset: str) -> FastPredictor:
    """The slider-speed evaluator of a preset's surrogate (shared, read-only)."""
    return FastPredictor(get_surrogate(preset))


@functools.lru_cache(maxsize=4)
def _prior_bands(preset: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The prior's 5-95 % bands of a preset's surrogate, sampled once per process (about
    4-8 s: ``python -m app`` computes them before the first page)."""
    return prior_bands(get_surrogate(preset))


@functools.lru_cache(maxsize=512)
def _sensitivity(preset: str, quantity: str, vessel: str) -> tuple[np.ndarray, np.ndarray]:
    """First and total indices (8, 3 locations) of a quantity at a vessel (cached)."""
    sur = get_surrogate(preset)
    if quantity == "cs":
        return sur.sobol("cs", vessel=vessel)
    g = sur.generalized(quantity, axis="time", vessel=vessel)
    return np.asarray(g.first), np.asarray(g.total)


@functools.lru_cache(maxsize=1)
def _network():
    return load_network("paper")


_NET = _network()
_VESSELS = list(_NET.names)
_TREES = [_NET.names[i] for i in _NET.terminal_arteries]
_VESSEL_TREES = st.vessel_trees(_NET.names, _NET.parent, _NET.paired_vein)


def _parameter(name: str) -> param.Number:
    spec = SPECS[name]
    return param.Number(default=spec.nominal, bounds=(spec.lower, spec.upper),
                        doc=f"{spec.description} [{spec.unit}]")


def _boundary(name: str) -> param.Number:
    spec = BOUNDARY_SPECS[name]
    return param.Number(default=st.boundary_nominal()[name], bounds=(spec.lower, spec.upper),
                        doc=f"{spec.description} [{spec.unit}]")


#: "What am I looking at?" beside each plot (plain language, for a class).
HELP = {
    "network": "The 27 large vessels: arteries (blue) from the right ventricle (RV) to the "
               "structured trees (hatched boxes: the small vessels, modelled as branching "
               "trees), and veins (red) from the trees to the left atrium (LA).",
    "pressure": "Blood pressure over one heartbeat at three points along the picked vessel. "
                "Lines: the surrogate's prediction; darker shading: its 90 % error band; "
                "faint band with dotted edges: the range (5–95 %) over every parameter value "
                "the surrogate covers.",
    "flow": "Volume of blood per second through the picked vessel over one heartbeat. The flow "
            "into the main pulmonary artery (MPA) is the model's prescribed inflow: only the "
            "cardiac output changes it.",
    "wss": "Wall shear stress: the drag of the flowing blood on the vessel wall, which the "
           "cells lining the wall sense; low or reversing values go with vessel remodelling.",
    "wave": "Wave intensity splits each change of pressure and flow into waves running "
            "forward from the heart (red) and backward as reflections (blue); compression "
            "waves raise the pressure, decompression waves lower it.",
    "distal": "Time-mean values inside one structured tree, from its root artery through the "
              "capillaries to its root vein, along the two extreme pathways (alpha: always "
              "the larger daughter, beta: always the smaller).",
}

#: What the two presets are, shown next to the switch.
PRESETS_TEXT = (
    "Both surrogates stand in for the same 1D model, solved with two sets of numerical "
    "settings. <b>Corrected</b> fixes the errors found in the published implementation "
    "(physical tree frequencies, the left-atrial area law, exact vessel lengths, the paper's "
    "Table-1 geometry, the viscosity constant, true Bessel functions, among others). "
    "<b>Reference</b> reproduces the published code, errors included, so its curves match the "
    "paper's figures. Mean pressures agree closely; pulse pressure and the distal profiles "
    "differ. Use Corrected unless you compare with the paper. <b>+ CO/wedge</b>: the same "
    "preset's surrogate with the cardiac output and the left-atrial (wedge) pressure as two "
    "more inputs, so their sliders move the prediction (it is a little less accurate at the "
    "resting values, where the eight-input one is trained).")

#: Relative prior standard deviation below which an output counts as fixed (a boundary
#: condition): the fixed ones sit at 1e-7 to 1e-4, the least varying free one at 2e-3.
NO_VARIANCE = 5e-4

#: Sobol' bar labels of the boundary inputs.
SOBOL_LABELS = {"cardiac_output": "CO", "la_mean_pressure": "LAP"}

#: Every input of the view: the eight parameters, then the two boundary inputs.
INPUTS: tuple[str, ...] = (*NAMES, *BOUNDARY_NAMES)


_UNIT_TEXT = UNIT_DISPLAY
# stiffnesses in scientific notation ("7.00e5"), the rest as plain decimals (numbro formats)
_SLIDER_FORMAT = {"alpha": "0.000", "beta": "0.000", "lrr_A": "0.0", "lrr_V": "0.0",
                  "r_min": "0.0000"}


def _slider_format(name: str):
    if name in _SLIDER_FORMAT:
        return _SLIDER_FORMAT[name]
    # a new model per widget: a Bokeh model belongs to one document (session)
    return CustomJSTickFormatter(code="return tick.toExponential(3).replace('e+', 'e')")

CSS = """
:host { font-family: Inter, 'Segoe UI', Helvetica, Arial, sans-serif; }
.hdr { display:flex; flex-wrap: wrap; align-items:center; justify-content:space-between;
       gap: 8px 24px;
       background: linear-gradient(90deg, #14325c, #1f4e8c); color:#fff;
       padding: 12px 22px; border-radius: 0; }
.hdr h1 { font-size: 21px; margin: 0; font-weight: 650; letter-spacing: .2px; }
.hdr .sub { font-size: 12.5px; opacity: .85; margin-top: 3px; }
.badge { font-size: 12px; background: rgba(255,255,255,.14); border-radius: 12px;
         padding: 4px 11px; display: inline-block; }
.badge.warn { background: #f5a623; color: #1f2d3d; font-weight: 600; }
.sec { font-size: 12px; font-weight: 700; color: #14325c; text-transform: uppercase;
       letter-spacing: .6px; margin: 4px 0 0 0; }
.desc { font-size: 11.5px; color: #5b6b7b; line-height: 1.3; margin-top: -6px; }
.note { font-size: 12px; color: #5b6b7b; line-height: 1.35; }
.ro-row { display:flex; flex-wrap: wrap; gap: 10px; }
.ro { background:#fff; border:1px solid #e3e8ee; border-radius: 8px; padding: 8px 14px;
      min-width: 150px; flex: 1 1 150px; }
.ro .lbl { font-size: 11.5px; color:#5b6b7b; text-transform: uppercase; letter-spacing: .4px; }
.ro .val { font-size: 22px; font-weight: 650; color:#1f2d3d; margin-top: 2px; }
.ro .val small { font-size: 12.5px; font-weight: 500; color:#5b6b7b; }
.ro .val small.alt { display:block; font-size: 11.5px; margin-top: -2px; }
.ro .ref { font-size: 11.5px; color:#7d8a97; margin-top: 1px; }
.legend { display:flex; flex-wrap: wrap; gap: 18px; font-size: 12px; color:#34495e;
          align-items:center; }
.legend span.sw { display:inline-block; width: 22px; height: 0; vertical-align: middle;
                  margin-right: 6px; border-top: 3px solid; }
.legend span.band { display:inline-block; width: 22px; height: 10px; vertical-align: middle;
                    margin-right: 6px; background: rgba(0,114,178,.18); }
.legend span.band.err { background: rgba(0,114,178,.45); }
.ro .pm { font-size: 0.7em; color: #5b6b7b; font-weight: 500; }
.notice { border-radius: 6px; padding: 8px 12px; font-size: 13px; line-height: 1.4;
          overflow-wrap: anywhere; }
.notice ul { margin: 4px 0 0 0; padding-left: 20px; }
.notice-info { background: #eef4fb; border: 1px solid #b7cde6; color: #1f2d3d; }
.notice-warning { background: #fff4e0; border: 1px solid #f5c26b; color: #5c3b00; }
.ro .plain { font-size: 11px; color:#7d8a97; margin-top: -1px; }
.ro .thr { font-size: 11px; color:#7d8a97; }
.ro.ro-high { border-color: #d55e00; }
.ro.ro-high .thr { color: #a63d00; font-weight: 600; }
.ro .delta { color: #1f4e8c; }
.ph-class { margin: 4px 4px 0 4px; }
.help { font-size: 11.5px; color:#5b6b7b; line-height: 1.35; margin-top: 2px; }
.tour-step { font-size: 13px; line-height: 1.4; }
.card-title { font-size: 14px; font-weight: 650; color:#1f2d3d; margin: 0; }
.card-sub { font-size: 12px; color:#5b6b7b; margin: 2px 0 0 0; }
"""

_CARD = {"background": "#ffffff", "border": "1px solid #e3e8ee", "border-radius": "10px",
         "box-shadow": "0 1px 2px rgba(16,24,40,.05)", "padding": "6px 10px"}


class Slider(pn.widgets.FloatSlider):
    """A FloatSlider whose browser changes are applied at once when served.

    Panel applies a change that arrives from the browser ``_debounce`` ms after it arrives
    (20 ms by default), to merge bursts. For this dashboard that wait was a fifth of a slider
    move's round trip (measured: the move's callback began 21-26 ms after the value reached
    the server, 4.5 ms without it). Changes that reach the server before the scheduled update
    runs are still applied together (Panel keeps them until then).
    """

    _debounce = 0


def _html(text: str, **kwargs) -> pn.pane.HTML:
    kwargs.setdefault("margin", (2, 5))
    return pn.pane.HTML(text, stylesheets=[CSS], **kwargs)


#: Digits Python may convert to an int in this process (see :func:`prepare_server`).
_INT_DIGITS = 1 << 17


def prepare_server() -> None:
    """Process set-up of a dashboard server, before the first request.

    Panel parses every query string into Python values when a session opens (its
    ``Location``), before this app sees the link; a value of more than 4300 digits then
    raised Python's integer-conversion limit and the page was a bare 500 error. Tornado caps
    the request head at 64 KiB, so raising the limit to 2**17 digits bounds the conversion
    (about 30 ms at worst) and lets the page open; the app's own reader
    (:func:`app.state.read_query`) then refuses the value with a notice.

    The document patches sent to the pages use :class:`app.wire.PatchSerializer` (arrays
    inline: three websocket frames a patch instead of two per array; references formed on
    look-up instead of for the whole document at every patch).
    """
    import sys

    from .wire import install

    if sys.get_int_max_str_digits() and sys.get_int_max_str_digits() < _INT_DIGITS:
        sys.set_int_max_str_digits(_INT_DIGITS)
    install()


def warm_classes(model: str | None = None) -> None:
    """Build one dashboard and its Bokeh models in the server process, before it serves.

    Bokeh applies the pages' messages and serialises the patches in worker threads while
    the event loop builds new sessions' dashboards, and param fills a class's parameter
    cache the first time the class is used: one thread reading a class's attributes while
    another filled them raised "dictionary changed size during iteration" in a new session's
    build under the load test (the page stayed empty). Built here once, before the first
    request and before a ``--procs`` fork, every class the page uses has its caches filled
    (:func:`param_classes_filled` tells which).
    """
    from bokeh.document import Document

    d = Dashboard(model=model) if model is not None else Dashboard()
    doc = Document()
    for viewable in (d.__panel__(), BrowserHistory(width=0, height=0, margin=0),
                     StyleSheetGuard(width=0, height=0, margin=0)):
        root = viewable.get_root(doc)
        viewable._cleanup(root)


def param_classes_filled() -> set[type]:
    """The ``param.Parameterized`` classes whose class-level parameter cache is filled."""
    filled, todo = set(), [param.Parameterized]
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        if getattr(getattr(cls, "_param__private", None), "params", None):
            filled.add(cls)
    return filled


def escape(text: Any) -> str:
    """Text for an HTML pane: ``<``, ``>`` and ``&`` escaped, so it shows as plain text."""
    return html.escape(str(text), quote=False)


def markdown_plain(text: Any) -> str:
    """Text for a Markdown pane shown literally: every ASCII punctuation character
    backslash-escaped (CommonMark), so no markup, link or HTML can come out of it."""
    return "".join("\\" + c if (c.isascii() and not c.isalnum() and not c.isspace()) else c
                   for c in str(text))


def notice_html(title: str, lines: list[str], kind: str = "warning") -> str:
    """An alert box of plain-text lines (escaped): a title and a bulleted list."""
    items = "".join(f"<li>{escape(line)}</li>" for line in lines)
    return (f"<div class='notice notice-{kind}' role='alert'><b>{escape(title)}</b>"
            f"<ul>{items}</ul></div>")


def _flex(*cards) -> pn.FlexBox:
    """Cards side by side that wrap onto new lines when the page is narrow."""
    return pn.FlexBox(*cards, flex_wrap="wrap", sizing_mode="stretch_width", margin=0)


def _card(title: str, subtitle: str, *objects, basis: int = 320, **kwargs) -> pn.Column:
    head = []
    if title or subtitle:
        head = [_html(f"<div class='card-title'>{title}</div>"
                      + (f"<div class='card-sub'>{subtitle}</div>" if subtitle else ""),
                      sizing_mode="stretch_width")]
    kwargs.setdefault("sizing_mode", "stretch_width")
    # flex basis: the width a card asks for before the row wraps; it may shrink below it on
    # a phone, but never below min-width 0 of its plots' own minimum
    styles = {**_CARD, "flex": f"1 1 {basis}px", "min-width": "0"}
    return pn.Column(*head, *objects, styles=styles, margin=(6, 6), **kwargs)


def _bokeh(fig, height: int) -> pn.pane.Bokeh:
    return pn.pane.Bokeh(fig, sizing_mode="stretch_width", height=height, margin=(0, 2))


def _served() -> bool:
    doc = pn.state.curdoc
    return bool(doc is not None and getattr(doc, "session_context", None) is not None)


def _fmt(value: float, digits: int = 3) -> str:
    if not np.isfinite(value):
        return "–"
    return f"{value:.{digits}g}" if abs(value) < 1000 else f"{value:,.0f}"


# --------------------------------------------------------------------------- dashboard


class Dashboard(pn.viewable.Viewer):
    """Interactive explorer of the pulmonary model's surrogate, with full-solver checks.

    Parameters
    ----------
    sync_url : bool, optional
        Keep parameters, surrogate, scenario, vessel and tree in the page's query string
        (default: when served).
    location : panel.io.location.Location, optional
        The location to sync with (default ``pn.state.location``; tests pass their own).
    queue : SolverQueue, optional
        Background queue of the Verify button (default the process-wide
        :data:`app.verify.QUEUE`).
    solver : callable, optional
        ``solver(params, preset) -> dict(record=..., elapsed_s=...)`` run in the queue
        (default :func:`app.verify.solve`; must be importable for process pools).
    fitter : callable, optional
        ``fitter(measurements, preset, noise_sd, files, seed, mcmc_seconds) -> dict``, the
        "Fit to measurements" job run in the same queue (default :func:`app.fit.fit`).
    fit_seconds : float, optional
        Wall-time bound of the fit's MCMC (default :data:`app.fit.MCMC_SECONDS`, or the
        environment variable ``PULMO_FIT_MCMC_SECONDS``).
    **params
        Initial values of the parameters below.
    """

    K_A = _parameter("K_A")
    K_ST = _parameter("K_ST")
    K_V = _parameter("K_V")
    alpha = _parameter("alpha")
    beta = _parameter("beta")
    lrr_A = _parameter("lrr_A")
    lrr_V = _parameter("lrr_V")
    r_min = _parameter("r_min")
    cardiac_output = _boundary("cardiac_output")
    la_mean_pressure = _boundary("la_mean_pressure")

    model = param.Selector(default="corrected", objects=list(st.MODELS),
                           doc="Surrogate: corrected or reference solver settings, with eight "
                               "inputs or ten (boundary-PRESET: cardiac output and wedge "
                               "pressure too).")
    scenario = param.Selector(default="nominal", objects=[*st.SCENARIOS, st.CUSTOM],
                              doc="Teaching scenario the parameters equal, or custom.")
    vessel = param.Selector(default="MPA", objects=_VESSELS, doc="Picked proximal vessel.")
    tree = param.Selector(default=st.DEFAULT_TREE, objects=_TREES,
                          doc="Structured tree of the distal profiles (its terminal artery).")
    location = param.Selector(default="proximal", objects=list(st.LOCATIONS),
                              doc="Location along the vessel for WIA, Sobol' bars and CS/WSS.")
    sensitivity = param.Selector(default="pressure", objects=list(st.SENSITIVITY_QUANTITIES),
                                 doc="Quantity of the Sobol' bars.")

    def __init__(self, *, sync_url: bool | None = None, url=None,
                 queue: SolverQueue | None = None,
                 solver: Callable[..., Mapping[str, Any]] | None = None,
                 fitter: Callable[..., Mapping[str, Any]] | None = None,
                 fit_seconds: float | None = None, **params):
        if "location" in params and not isinstance(params["location"], str):
            url = params.pop("location")  # the URL location (older keyword)
        self._models = available_models()
        self._queue = queue if queue is not None else QUEUE
        self._solver = solver if solver is not None else solve
        self._fitter = fitter if fitter is not None else fitting.fit
        self._fit_seconds = (float(fit_seconds) if fit_seconds is not None
                             else fitting.default_mcmc_seconds())
        self._fit_job: dict[str, Any] | None = None
        #: The last fit shown: its first answer, then its posterior (see app.fit).
        self.fit_answer: dict[str, Any] | None = None
        self._url_messages: list[str] = []
        self._url_timer = None
        #: the page's own history (Back/Forward) when served: see app.history
        self._history: BrowserHistory | None = None
        if url is None and (sync_url if sync_url is not None else _served()):
            url = pn.state.location
            if _served():
                self._history = BrowserHistory(width=0, height=0, margin=0)
        #: served: Bokeh's unchanged style-sheet rewrites skipped (see app.paint)
        self._paint_guard = (StyleSheetGuard(width=0, height=0, margin=0) if _served()
                             else None)
        self._location = url
        if not self._models:
            super().__init__(**params)
            self._layout = self._no_surrogate_layout()
            return
        default = "corrected" if "corrected" in self._models else self._models[0]
        if "model" in params and params["model"] not in self._models:
            self._url_messages.append(f"The {params['model']} surrogate is not available yet; "
                                      f"showing the {default} surrogate.")
            params["model"] = default
        params.setdefault("model", default)
        # keywords are read exactly as a link's query would be, so that the two give the
        # same view (a scenario keyword sets its values, explicit values win); the link of a
        # served page comes last and wins
        query = {k: (",".join(v) if k == "pins" and not isinstance(v, str) else str(v))
                 for k, v in params.items() if v is not None}
        state, messages = self._read_state(query, params["model"])
        if messages:
            raise ValueError("Dashboard keywords: " + " ".join(messages))
        if self._location is not None:
            url_query, read_messages = st.read_query(self._location.search)
            state, messages = self._read_state({**query, **url_query}, state.model)
            self._url_messages += read_messages + messages
        super().__init__(**self._state_params(state))
        self._pin_keys: list[str] = []
        self.param.model.objects = list(self._models)
        self._sur = get_surrogate(self.model)
        self._predictor = get_predictor(self.model)
        self._time = np.asarray(self._sur.layout["pressure"]["coords"]["time"], dtype=float)
        # what the view shows (NaN outside it, see _predict) and the whole prediction, made
        # when something needs it (the CSV, Verify) and kept for the same inputs
        self._pred = None
        self._err = None
        self._full: tuple[tuple, dict, dict | None] | None = None
        self._pins: list[dict[str, Any]] = []
        self._solver_record: dict[str, np.ndarray] | None = None
        self._verified_point: dict[str, float] | None = None
        self._job: dict[str, Any] | None = None
        #: served: Bokeh's session context, to tell when the page's browser has left
        self._session_ctx = pn.state.curdoc.session_context if _served() else None
        #: Seconds per parameter update, server side (evaluation, plot data, dispatch).
        self.update_times: collections.deque[float] = collections.deque(maxlen=1000)
        self.last_update_s = float("nan")
        self._build_widgets()
        self._build_figures()
        self._layout = self._build_layout()
        self._predict()
        for key in state.pins:
            self._add_pin(key)
        self._unpin_button.disabled = not self._pins
        self._refresh_all()
        self.param.watch(self._params_changed, list(INPUTS))
        self.param.watch(self._scenario_changed, ["scenario"])
        self.param.watch(self._model_changed, ["model"])
        self.param.watch(self._vessel_changed, ["vessel"])
        self.param.watch(self._tree_changed, ["tree"])
        self.param.watch(self._location_changed, ["location"])
        self.param.watch(self._sensitivity_changed, ["sensitivity"])
        if self._location is not None:
            self._flush_url()
            self._location.param.watch(self._url_changed, ["search"])
        if self._history is not None:
            self._history.param.watch(self._history_popped, ["pops"])
        if _served():
            pn.state.on_session_destroyed(self._session_destroyed)

    def _session_destroyed(self, session_context) -> None:
        """Bokeh frees the closed page's session: give up its background jobs (a page
        waiting for one has already done so, see :meth:`_page_gone`)."""
        for attr in ("_fit_job", "_job"):
            job = getattr(self, attr)
            setattr(self, attr, None)
            if job is not None:
                self._abandon(job)

    def _page_gone(self) -> bool:
        """Whether the served page's browser has left: its session has no connection.

        Bokeh keeps a closed page's session for ``unused_session_lifetime_milliseconds``
        before it destroys it (a page still loading has no connection yet either); a job
        waiting for a page that has left is given up as soon as this is seen, so a room of
        closed tabs does not keep the shared solver busy. (Bokeh has no hook for a
        connection's end; its session context's ``session`` counts the connections.)
        """
        session = getattr(self._session_ctx, "session", None)
        return session is not None and session.connection_count == 0

    def _abandon(self, job: dict[str, Any]) -> None:
        """The page that asked for ``job`` has left: cancel the job if it still waits in
        the queue (a running one finishes in its worker and its result is discarded)."""
        if job["cancelled"]:
            return
        job["cancelled"] = True
        cancelled = self._queue.cancel(job["future"])
        LOG.info("session closed: %s", f"queued {job['kind']} cancelled" if cancelled
                 else f"running {job['kind']} released (its result is discarded)")

    def __panel__(self):
        return self._layout

    # ------------------------------------------------------------------ notebooks, handouts

    #: Names of :attr:`plots`, in page order.
    PLOT_NAMES = ("network", "pressure", "flow", "wss", "wave", "sobol", "distal_pressure",
                  "distal_flow", "distal_wss", "distal_cs")

    @property
    def plots(self) -> dict[str, pn.pane.Bokeh]:
        """The dashboard's plots by name (:attr:`PLOT_NAMES`), as Panel panes that follow
        its state: show one in a notebook cell (``d.plots["pressure"]``) and it redraws when
        a parameter changes; ``d.plots["pressure"].object`` is the Bokeh figure."""
        return {name: self._panes[name] for name in self.PLOT_NAMES}

    def save(self, path: str | Path, *, plot: str | None = None,
             resources: str | None = None) -> Path:
        """Save a static snapshot of the current view, for a handout.

        Parameters
        ----------
        path : str or Path
            ``*.html``: the whole dashboard (or one plot), a page that opens without a
            server (plots keep their zoom and hover; sliders do not recompute). ``*.csv``:
            :meth:`csv_text` (readouts and every output).
        plot : str, optional
            One of :attr:`PLOT_NAMES`: save only that plot (HTML only).
        resources : {'inline', 'cdn'}, optional
            Where the page gets Bokeh's and Panel's JavaScript: ``'inline'`` (in the file,
            about 3 MB; opens offline) or ``'cdn'`` (from the internet when opened; 0.5 MB).
            Default inline for one plot, cdn for the whole dashboard (inlining the whole
            page takes about a minute on two cores: Panel re-resolves every stylesheet).

        Returns
        -------
        Path
            The file written.

        Raises
        ------
        ValueError
            For another suffix, an unknown plot, or a plot with a CSV.

        Examples
        --------
        >>> d = Dashboard(scenario="rarefaction")               # doctest: +SKIP
        >>> d.save("rarefaction.html")                          # doctest: +SKIP
        >>> d.save("pressure.html", plot="pressure")            # doctest: +SKIP
        >>> d.save(d.csv_filename())                            # doctest: +SKIP
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if plot is not None and plot not in self.PLOT_NAMES:
            raise ValueError(f"unknown plot {plot!r}; choose from {', '.join(self.PLOT_NAMES)}")
        if suffix == ".csv":
            if plot is not None:
                raise ValueError("a CSV holds the whole prediction; leave out plot=")
            path.write_text(self.csv_text())
            return path
        if suffix not in (".html", ".htm"):
            raise ValueError(f"cannot save {path.name!r}: use a .html or .csv file name")
        if resources not in (None, "inline", "cdn"):
            raise ValueError(f"resources must be 'inline' or 'cdn', not {resources!r}")
        if plot is not None:
            obj = pn.pane.Bokeh(self._panes[plot].object, sizing_mode="stretch_width",
                                height=self._panes[plot].height)
        else:
            obj = self._layout
        label = (st.SCENARIOS[self.scenario].label if self.scenario in st.SCENARIOS
                 else "custom parameters")
        obj.save(str(path), resources=resources or ("inline" if plot else "cdn"),
                 title=f"{TITLE}: {label}", embed=False)
        return path

    def csv_filename(self) -> str:
        """The download's file name: surrogate, scenario and the changed inputs."""
        return self._csv_name()

    # ------------------------------------------------------------------ state

    @property
    def boundary_live(self) -> bool:
        """Whether the surrogate has the two boundary inputs (a ten-input surrogate): then
        the cardiac-output and left-atrial-pressure sliders drive the prediction; with an
        8-input one they are fixed at the shipped waveforms' values."""
        return set(BOUNDARY_NAMES) <= set(self._sur.names)

    def point(self) -> dict[str, float]:
        """The current eight parameters. [units of ``model.params.PARAMETERS``]"""
        return {name: float(getattr(self, name)) for name in NAMES}

    def boundary(self) -> dict[str, float]:
        """The current boundary inputs: cardiac output [L/min] and mean left-atrial (wedge)
        pressure [mmHg]."""
        return {name: float(getattr(self, name)) for name in BOUNDARY_NAMES}

    def inputs(self) -> dict[str, float]:
        """The eight parameters and the two boundary inputs (:meth:`point` and
        :meth:`boundary`)."""
        return {**self.point(), **self.boundary()}

    def _solver_inputs(self) -> dict[str, float]:
        # an 8-input surrogate assumes the shipped waveforms exactly: give the solver no
        # boundary inputs then (bit-identical to the runs the surrogate was trained on)
        return self.inputs() if self.boundary_live else self.point()

    def view_state(self) -> st.ViewState:
        """What the URL holds: every choice of the view (:class:`app.state.ViewState`)."""
        return st.ViewState(self.inputs(), self.model, self.scenario, self.vessel, self.tree,
                            self.location, self.sensitivity, tuple(self._pin_keys))

    @property
    def prediction(self):
        """The surrogate's prediction at the current parameters (group -> ndarray)."""
        return self._full_prediction()[0]

    def _full_prediction(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
        """Every output and its error band at the current inputs (made once per point)."""
        inputs = self.inputs()
        key = (self.model, *inputs.values())
        if self._full is None or self._full[0] != key:
            pred, err = self._predictor.predict_with_error(inputs)
            self._full = (key, pred, err)
        return self._full[1], self._full[2]

    def readout(self) -> st.Readout:
        """Readout numbers of the current prediction (cardiac output and left-atrial pressure
        are the boundary inputs, so PVR follows them)."""
        b = self.boundary()
        return st.compute_readout(self._pred, _VESSELS, _NET.la_outlets, self.vessel,
                                  self.location, cardiac_output=b["cardiac_output"],
                                  la_mean=b["la_mean_pressure"])

    def _nominal(self, sur: Surrogate | None = None) -> dict[str, float]:
        """Nominal values of every input: Table 2 and the shipped waveforms."""
        return {**{k: SPECS[k].nominal for k in NAMES}, **st.boundary_nominal()}

    def _bounds(self, sur: Surrogate | None = None) -> dict[str, tuple[float, float]]:
        sur = self._sur if sur is None else sur
        return {**st.boundary_bounds(), **sur.bounds}

    def _scenarios(self, sur: Surrogate | None = None) -> dict[str, st.Scenario]:
        sur = self._sur if sur is None else sur
        return st.scenarios_for(sur.names)

    # ------------------------------------------------------------------ URL

    def _read_state(self, query: Mapping[str, str], model: str
                    ) -> tuple[st.ViewState, list[str]]:
        sur = get_surrogate(model if model in self._models else self._models[0])
        chosen = query.get("model", model)
        if chosen in self._models:
            sur = get_surrogate(chosen)
        fixed = [] if set(BOUNDARY_NAMES) <= set(sur.names) else list(BOUNDARY_NAMES)
        return st.ViewState.from_query(
            query, nominal=self._nominal(sur), bounds=self._bounds(sur), models=self._models,
            vessels=_VESSELS, trees=_TREES, default_model=model, fixed=fixed,
            vessel_trees=_VESSEL_TREES, scenarios=self._scenarios(sur))

    @staticmethod
    def _state_params(state: st.ViewState) -> dict[str, Any]:
        return dict(state.params, model=state.model, scenario=state.scenario,
                    vessel=state.vessel, tree=state.tree, location=state.location,
                    sensitivity=state.sensitivity)

    def _state_from_url(self, search: str, model: str) -> tuple[st.ViewState, list[str]]:
        query, read_messages = st.read_query(search)
        state, messages = self._read_state(query, model)
        return state, read_messages + messages

    def _write_url(self) -> None:
        """Write the view to the query string, 0.4 s after the last change when served.

        Panel's location adds a browser-history entry per change; waiting until a slider
        rests keeps one entry per setting instead of one per step.
        """
        if self._location is None:
            return
        if self._url_messages and not getattr(self, "_applying_state", False):
            # the notice is about the link as it was opened: gone at the next change
            self._url_messages = []
            self._show_url_messages()
        if not _served():
            self._flush_url()
            return
        if self._url_timer is not None:
            self._url_timer.stop()
        self._url_timer = pn.state.add_periodic_callback(self._flush_url, period=URL_DELAY_MS,
                                                         count=1)

    def _flush_url(self) -> None:
        self._url_timer = None
        search = "?" + urllib.parse.urlencode(self.view_state().to_query())
        if self._history is not None:
            # served: the page's history component pushes the entry (Panel's location would
            # push one too, and does not hear Back/Forward)
            self._last_search = search
            self._history.push = search
            return
        if self._location.search != search:
            self._last_search = search
            self._location.search = search

    def _history_popped(self, event) -> None:
        """Back or Forward in the browser: show the view of that entry, push nothing."""
        search = self._history.popped
        state, messages = self._state_from_url(search, self.model)
        self._apply_state(state)
        self._url_messages = messages
        self._show_url_messages()
        if self._url_timer is not None:
            self._url_timer.stop()
            self._url_timer = None
        self._last_search = search
        with param.parameterized.discard_events(self._history):
            self._history.push = search  # already in the address bar

    def _url_changed(self, event) -> None:
        # the browser navigated (back/forward, or a typed link) to another query: apply the
        # whole view it holds, clamped, with its notices
        if event.new == getattr(self, "_last_search", None):
            return
        state, messages = self._state_from_url(event.new, self.model)
        self._apply_state(state)
        self._url_messages = messages
        self._show_url_messages()
        self._flush_url()

    def _apply_state(self, state: st.ViewState) -> None:
        """Show ``state``: every choice at once, then the pins."""
        self._applying_state = True
        try:
            with pn.io.hold():
                if state.model != self.model:
                    self.model = state.model
                values = self._state_params(state)
                values.pop("model")
                self.param.update(**values)
                if list(state.pins) != self._pin_keys:
                    self._clear_pins()
                    for key in state.pins:
                        self._add_pin(key)
                    self._redraw_pins()
        finally:
            self._applying_state = False

    def _show_url_messages(self) -> None:
        if self._url_messages:
            self._url_alert.object = notice_html("Some values in the link could not be used:",
                                                 self._url_messages)
            self._url_alert.visible = True
        else:
            self._url_alert.visible = False

    # ------------------------------------------------------------------ widgets

    def _build_widgets(self) -> None:
        self._model_widget = pn.widgets.RadioButtonGroup.from_param(
            self.param.model, options={st.MODEL_LABELS.get(m, m): m for m in self._models},
            color="primary", variant="outline", sizing_mode="stretch_width",
            margin=(2, 5),
            # four labels side by side overflow a phone: stack them when there are more than 2
            orientation="vertical" if len(self._models) > 2 else "horizontal")
        missing = [m for m in st.MODELS if m not in self._models]
        self._model_note = _html("", sizing_mode="stretch_width")
        self._model_help = _html(f"<div class='note'>{PRESETS_TEXT}</div>",
                                 sizing_mode="stretch_width", css_classes=["model-help"])
        self._model_missing = missing
        self._scenario_widget = pn.widgets.Select.from_param(
            self.param.scenario, options=self._scenario_options(), label="",
            sizing_mode="stretch_width", margin=(2, 5), css_classes=["scenario-select"])
        self._scenario_text = _html("", sizing_mode="stretch_width",
                                    css_classes=["scenario-text"])
        self._sliders: dict[str, Slider] = {}
        self._slider_rows = []
        bounds = self._bounds()
        for name in INPUTS:
            boundary = name in BOUNDARY_SPECS
            spec = BOUNDARY_SPECS[name] if boundary else SPECS[name]
            lo, hi = bounds[name]
            nominal = st.boundary_nominal()[name] if boundary else spec.nominal
            if boundary:
                label, fmt = st.BOUNDARY_LABELS[name], "0.00"
                # the shipped waveforms' values are not round: a step that lands on the bounds
                step = 0.05 if name == "cardiac_output" else 0.1
                desc = spec.description
            else:
                unit = _UNIT_TEXT.get(spec.unit, spec.unit)
                label = f"{spec.symbol}" + (f" [{unit}]" if unit else "")
                fmt, step = _slider_format(name), st.slider_step(lo, hi, spec.nominal)
                desc = spec.description
            slider = Slider.from_param(
                getattr(self.param, name), label=label, start=lo, end=hi, step=step,
                format=fmt, sizing_mode="stretch_width", css_classes=[f"slider-{name}"],
                margin=(2, 8), bar_color="#1f4e8c")
            del nominal
            self._sliders[name] = slider
            desc_pane = _html(f"<div class='desc'><b>{escape(st.PLAIN_NAMES[name])}</b>: "
                              f"{escape(desc)}.</div>",
                              sizing_mode="stretch_width", margin=(0, 10, 6, 10))
            row = pn.Column(slider, desc_pane, sizing_mode="stretch_width", margin=0)
            if not boundary:
                self._slider_rows.append(row)
            else:
                self._boundary_rows = [*getattr(self, "_boundary_rows", []), row]
        self._boundary_note = _html("", sizing_mode="stretch_width",
                                    css_classes=["boundary-note"])
        self._set_boundary_widgets()
        self._vessel_widget = pn.widgets.Select.from_param(
            self.param.vessel, label="Vessel", options=[],
            groups={"Arteries": [v for v in _VESSELS if not _NET.is_vein[_VESSELS.index(v)]],
                    "Veins": [v for v in _VESSELS if _NET.is_vein[_VESSELS.index(v)]]},
            width=130, margin=(2, 5), css_classes=["vessel-select"])
        self._tree_widget = pn.widgets.Select.from_param(
            self.param.tree, label="Structured tree",
            options={f"{a} → {_NET.names[_NET.paired_vein[_NET.index(a)]]}": a for a in _TREES},
            width=170, margin=(2, 5), css_classes=["tree-select"])
        self._location_widget = pn.widgets.RadioButtonGroup.from_param(
            self.param.location, color="primary", variant="outline",
            margin=(2, 5), width=230, css_classes=["location-picker"])
        self._sensitivity_widget = pn.widgets.RadioButtonGroup.from_param(
            self.param.sensitivity, options={"pressure": "pressure", "flow": "flow",
                                             "WSS": "wss", "CS": "cs"},
            color="primary", variant="outline", margin=(2, 5), width=260)
        self._pin_button = pn.widgets.Button(label="Pin for comparison", color="default",
                                             sizing_mode="stretch_width", margin=(4, 5),
                                             css_classes=["pin-button"])
        self._unpin_button = pn.widgets.Button(label="Clear pins", color="light",
                                               disabled=True, width=100, margin=(4, 5))
        self._pin_button.on_click(self._pin)
        self._unpin_button.on_click(self._unpin)
        self._download = pn.widgets.FileDownload(
            callback=self._csv, filename=self._csv_name(), label="Download prediction (CSV)",
            color="default", sizing_mode="stretch_width", margin=(4, 5), embed=False)
        self._verify_button = pn.widgets.Button(label="Verify with the full solver",
                                                color="primary",
                                                sizing_mode="stretch_width", margin=(4, 5),
                                                css_classes=["verify-button"])
        self._cancel_button = pn.widgets.Button(label="Cancel", color="warning",
                                                visible=False, width=90, margin=(4, 5))
        self._verify_button.on_click(self._verify)
        self._cancel_button.on_click(self._cancel)
        self._progress = pn.indicators.Progress(active=True, value=-1, visible=False,
                                                sizing_mode="stretch_width", height=8,
                                                bar_color="primary", margin=(2, 8))
        self._verify_text = _html("<div class='note'>Runs the 1D model for the current "
                                  "parameters in a background process (about a second) and "
                                  "overlays its curves (black dashed).</div>",
                                  sizing_mode="stretch_width", css_classes=["verify-status"])
        self._verify_alert = pn.pane.Alert("", alert_type="success", visible=False,
                                           sizing_mode="stretch_width", margin=(4, 5),
                                           css_classes=["verify-result"])
        # user text (the link) is shown as escaped plain text, never as Markdown or HTML
        self._url_alert = _html("", visible=False, sizing_mode="stretch_width",
                                margin=(6, 6), css_classes=["url-alert"])
        self._show_url_messages()
        self._readout_pane = _html("", sizing_mode="stretch_width", margin=(4, 6))
        self._legend_pane = _html("", sizing_mode="stretch_width", margin=(8, 10, 2, 10))
        self._header = _html("", sizing_mode="stretch_width", margin=0)
        self._help_panes = {k: _html(f"<div class='help'><b>What am I looking at?</b> "
                                     f"{text}</div>", sizing_mode="stretch_width",
                                     css_classes=[f"help-{k}"])
                            for k, text in HELP.items()}
        self._build_tour()
        self._build_fit()

    # ------------------------------------------------------------------ fit to measurements

    def _build_fit(self) -> None:
        note = ("<div class='note'>Upload a CSV in the format <code>simulate --output</code> "
                "writes (any rows and value columns: <code>time_in_cycle_s, vessel_name, "
                "location, pressure_mmHg, flow_ml_s</code>) or a JSON of catheter summaries "
                "(e.g. <code>{\"MPA\": {\"systolic_mmHg\": 32, \"diastolic_mmHg\": 12, "
                "\"mean_mmHg\": 19}}</code>), or type the main pulmonary artery's pressures. "
                "The fit runs on the surrogate in the background (the same queue as Verify): "
                "the MAP and approximate marginals first, then the MCMC posterior, the "
                "identifiability verdicts and the full solver at the MAP.</div>")
        self._fit_help = _html(note, sizing_mode="stretch_width")
        self._fit_file = pn.widgets.FileInput(accept=".csv,.json", multiple=False,
                                              margin=(4, 5), css_classes=["fit-file"])
        self._fit_file.param.watch(self._fit_uploaded, ["value"])
        self._fit_inputs = {
            key: pn.widgets.FloatInput(label=f"{label} [mmHg]", value=None, start=0.0,
                                       end=250.0, width=120, margin=(2, 5),
                                       css_classes=[f"fit-{key}"])
            for key, label in (("systolic", "Systolic"), ("diastolic", "Diastolic"),
                               ("mean", "Mean"))}
        self._fit_noise = pn.widgets.FloatInput(label="Noise sd [mmHg]", value=1.0, start=0.01,
                                                end=50.0, width=120, margin=(2, 5),
                                                css_classes=["fit-noise"])
        self._fit_values_button = pn.widgets.Button(label="Fit typed pressures",
                                                    color="primary", margin=(4, 5),
                                                    css_classes=["fit-values-button"])
        self._fit_values_button.on_click(self._fit_values)
        self._fit_cancel_button = pn.widgets.Button(label="Cancel fit", color="warning",
                                                    visible=False, width=100, margin=(4, 5),
                                                    css_classes=["fit-cancel"])
        self._fit_cancel_button.on_click(self._fit_cancel)
        self._fit_map_button = pn.widgets.Button(label="Set the sliders to the MAP",
                                                 disabled=True, margin=(4, 5),
                                                 css_classes=["fit-map-button"])
        self._fit_map_button.on_click(self._fit_set_map)
        self._fit_progress = pn.indicators.Progress(active=True, value=-1, visible=False,
                                                    sizing_mode="stretch_width", height=8,
                                                    bar_color="primary", margin=(2, 8))
        # every text here may carry user input (file names, contents, typed values, the
        # reader's messages): shown escaped, as plain text
        self._fit_status = _html("", sizing_mode="stretch_width", css_classes=["fit-status"])
        self._fit_table = _html("", sizing_mode="stretch_width", css_classes=["fit-table"])
        self._fit_verdicts = _html("", sizing_mode="stretch_width",
                                   css_classes=["fit-verdicts"])
        self._fit_intervals = views.IntervalFigure(list(self._sur.names))
        self._fit_predictive = views.PredictiveFigure()
        self._fit_plots = pn.FlexBox(
            pn.Column(_bokeh(self._fit_intervals.figure, 260), sizing_mode="stretch_width",
                      margin=0, styles={"flex": "1 1 320px", "min-width": "0"}),
            pn.Column(_bokeh(self._fit_predictive.figure, 260), sizing_mode="stretch_width",
                      margin=0, styles={"flex": "1 1 320px", "min-width": "0"}),
            sizing_mode="stretch_width", visible=False, margin=0)

    def _fit_say(self, text: str, kind: str = "note") -> None:
        self._fit_status.object = f"<div class='{kind}'>{escape(text)}</div>"

    def _fit_uploaded(self, event) -> None:
        if not event.new:
            return
        try:
            data = fitting.measurements_from_upload(self._fit_file.filename or "", event.new)
        except fitting.FitInputError as exc:
            self._fit_say(f"Cannot fit this file: {exc}", "fit-error")
            return
        asyncio.ensure_future(self.fit(data))

    async def _fit_values(self, event=None) -> None:
        try:
            data = fitting.measurements_from_values(
                *(self._fit_inputs[k].value for k in ("systolic", "diastolic", "mean")))
        except fitting.FitInputError as exc:
            self._fit_say(f"Cannot fit these values: {exc}", "fit-error")
            return
        await self.fit(data)

    async def fit(self, data) -> dict[str, Any] | None:
        """Fit measurements (:class:`model.uq.calibrate.Measurements`) in the background
        queue, showing the first answer and then the posterior; returns the final answer
        (None when refused, cancelled or failed)."""
        if self._fit_job is not None:
            self._fit_say("A fit is already running; cancel it first.", "fit-error")
            return None
        noise = self._fit_noise.value
        noise_sd = {"pressure": float(noise)} if noise else None
        files = fitting.FitFiles.new()
        try:
            future = self._queue.submit(self._fitter, data, self.model, noise_sd, files, 0,
                                        self._fit_seconds)
        except QueueFull as exc:
            self._fit_say(f"Solver busy: {exc}.", "fit-error")
            files.remove()
            return None
        job = {"future": future, "cancelled": False, "t0": time.perf_counter(),
               "kind": "fit", "files": files, "first": False, "model": self.model}
        self._fit_job = job
        self.fit_answer = None
        self._fit_map_button.disabled = True
        self._fit_values_button.disabled = True
        self._fit_cancel_button.visible = True
        self._fit_progress.visible = True
        self._fit_verdicts.object = ""
        self._fit_say(f"Fitting {data.source} ({data.n_values} values) ...")
        try:
            result = await self._wait_job(job, self._fit_poll)
            if job["cancelled"]:
                return None
        except asyncio.CancelledError:
            return None
        except Exception as exc:  # the fit's own errors arrive here from the worker
            self._fit_say(f"The fit failed ({type(exc).__name__}): {exc}", "fit-error")
            return None
        else:
            self._show_fit(result, final=True)
            return result
        finally:
            if self._fit_job is job:
                self._fit_job = None
            files.remove()
            self._reset_job_controls(self._fit_values_button, self._fit_cancel_button,
                                     self._fit_progress)

    def _fit_poll(self, job: dict[str, Any]) -> None:
        elapsed = time.perf_counter() - job["t0"]
        ahead = self._queue.position(job["future"])
        if ahead:
            self._fit_say(f"The solver queue is busy: {ahead} run(s) ahead of this fit. "
                          f"Waiting {elapsed:.1f} s ...")
            return
        if not job["first"]:
            answer = job["files"].first_answer()
            if answer is not None:
                job["first"] = True
                self._show_fit(answer, final=False)
        line = job["files"].last_progress()
        stage = ("first answer shown; sampling the posterior" if job["first"]
                 else "finding the MAP")
        self._fit_say(f"Fitting ({stage}) ... {elapsed:.0f} s" + (f". {line}" if line else ""))

    def _show_fit(self, answer: Mapping[str, Any], final: bool) -> None:
        self.fit_answer = dict(answer)
        rows = fitting.marginal_rows(answer, self._bounds())
        series = answer["series"][0]
        with pn.io.hold():
            self._fit_intervals.set(rows)
            self._fit_predictive.set(
                fitting.predictive_data(answer, 0), waveform=series["times"] is not None,
                y_label=f"{series['group']} at {series['vessel']} {series['location']} "
                        f"[{series['unit']}]", stats=series["stats"])
            self._fit_plots.visible = True
            what = ("Posterior (MCMC)" if final else
                    "Laplace approximation at the MAP (preliminary: the MCMC is running)")
            head = ("<tr><th>input</th><th>MAP</th><th>median</th><th>5-95 %</th>"
                    + ("<th>identifiability (95 % profile)</th>" if final else "") + "</tr>")
            body = "".join(
                f"<tr><td>{escape(r['name'])}</td><td>{_fmt(r['map'], 4)}</td>"
                f"<td>{_fmt(r['q50'], 4)}</td><td>{_fmt(r['q05'], 3)} – {_fmt(r['q95'], 3)}</td>"
                + (f"<td>{escape(r['verdict'] or '')}</td>" if final else "") + "</tr>"
                for r in rows)
            more = (f" Plot: the first of {len(answer['series'])} measured series."
                    if len(answer["series"]) > 1 else "")
            self._fit_table.object = (f"<div class='note'><b>{escape(what)}</b>.{escape(more)}"
                                      f"</div><table class='fit'>{head}{body}</table>")
            if final:
                lines = fitting.verdict_lines(answer) + [str(n) for n in answer.get("notes", [])]
                self._fit_verdicts.object = (
                    "<ul class='note'>" + "".join(f"<li>{escape(x)}</li>" for x in lines)
                    + "</ul>")
                t = answer.get("timings", {}).get("total_s")
                self._fit_say(f"Fit done in {t:.0f} s." if t is not None else "Fit done.")
            else:
                self._fit_say(f"First answer after {answer.get('elapsed_s', 0):.1f} s; "
                              "sampling the posterior ...")
            self._fit_map_button.disabled = False
        self._push()

    async def _wait_job(self, job: dict[str, Any],
                        poll: Callable[[dict[str, Any]], None]) -> Any:
        """Wait for a background job's result (Verify or a fit), calling ``poll(job)`` every
        0.25 s; None once the job is cancelled, or given up because the page has left
        (looked at every 0.05 s: a waiting solve is withdrawn before the one ahead of it,
        0.3 s at the least, ends). The worker's own errors are raised here."""
        waiting = asyncio.wrap_future(job["future"])
        polled = float("-inf")
        while not job["cancelled"]:
            done, _ = await asyncio.wait({waiting}, timeout=0.05)
            if done:
                return waiting.result()
            if self._page_gone():
                self._abandon(job)
                return None
            if time.perf_counter() - polled >= 0.25:
                polled = time.perf_counter()
                poll(job)
        return None

    @staticmethod
    def _reset_job_controls(start_button, cancel_button, progress) -> None:
        """A background job's controls once it is over: start again, no cancel, no progress."""
        start_button.disabled = False
        cancel_button.visible = False
        progress.visible = False

    def _stop_job(self, job: dict[str, Any], start_button, cancel_button, progress) -> bool:
        """Cancel a queued background job (Verify or a fit) and reset its controls; True if
        it had not started (False: it finishes in the background, its result discarded)."""
        job["cancelled"] = True
        stopped = self._queue.cancel(job["future"])
        self._reset_job_controls(start_button, cancel_button, progress)
        return stopped

    def _fit_cancel(self, event=None) -> None:
        job = self._fit_job
        if job is None:
            return
        self._fit_job = None
        stopped = self._stop_job(job, self._fit_values_button, self._fit_cancel_button,
                                 self._fit_progress)
        self._fit_say("Fit cancelled" + ("." if stopped else " (the fit already running "
                                          "finishes in the background; its result is "
                                          "discarded)."))

    def _fit_set_map(self, event=None) -> None:
        """Set the sliders to the fitted MAP (the inputs the surrogate has; the URL follows)."""
        answer = self.fit_answer
        if not answer:
            return
        bounds = self._bounds()
        values = {k: float(min(max(v, bounds[k][0]), bounds[k][1]))
                  for k, v in answer["map"].items() if k in bounds and k in INPUTS}
        self.param.update(**values)

    # ------------------------------------------------------------------ tour

    def _build_tour(self) -> None:
        self._tour_step = -1
        self._tour_text = _html("<div class='note'>Seven short steps through the scenarios "
                                "(five with a surrogate without the boundary inputs), about "
                                "15 minutes with a class. Each step sets the view; read the "
                                "cards and plots it points to.</div>",
                                sizing_mode="stretch_width", css_classes=["tour-text"])
        self._tour_prev = pn.widgets.Button(label="◀ Back", disabled=True, width=90,
                                            margin=(4, 5), css_classes=["tour-prev"])
        self._tour_next = pn.widgets.Button(label="Start the tour ▶", color="primary",
                                            width=150, margin=(4, 5), css_classes=["tour-next"])
        self._tour_prev.on_click(lambda e: self.tour(self._tour_step - 1))
        self._tour_next.on_click(lambda e: self.tour(self._tour_step + 1))
        self._tour_card = pn.Card(
            self._tour_text, pn.Row(self._tour_prev, self._tour_next, margin=0),
            title="Guided tour for a class", collapsed=False, sizing_mode="stretch_width",
            margin=(6, 6), css_classes=["tour"], header_background="#eef2f7")

    def tour_steps(self) -> list[st.TourStep]:
        """The steps of the guided tour for the current surrogate."""
        return st.tour_steps(self.boundary_live)

    def tour(self, step: int) -> st.TourStep | None:
        """Open step ``step`` (0-based) of the guided tour: set its view (pinning the
        nominal scenario where the step compares with it) and show its text."""
        steps = self.tour_steps()
        if not 0 <= step < len(steps):
            return None
        s = steps[step]
        with pn.io.hold():
            if s.pin and self._pin_keys != ["nominal"]:  # compare with the healthy lung
                self._clear_pins()
                self._add_pin("nominal")
                self._redraw_pins()
            self.param.update(**s.view)
        self._tour_step = step
        self._tour_text.object = (f"<div class='tour-step'><b>{escape(s.title)}</b> "
                                  f"<span class='note'>(step {step + 1} of {len(steps)})</span>"
                                  f"<div class='note'>{escape(s.text)}</div></div>")
        self._tour_prev.disabled = step == 0
        self._tour_next.disabled = step == len(steps) - 1
        self._tour_next.label = "Next ▶"
        self._write_url()
        return s

    def _build_figures(self) -> None:
        h, h_top = 265, 350
        self._figs = {
            "pressure": views.CurveFigure(
                "pressure", st.LOCATIONS, views.LOCATION_COLORS,
                {k: k for k in st.LOCATIONS}, "time [s]", "pressure [mmHg]", height=h_top),
            "flow": views.CurveFigure(
                "flow", st.LOCATIONS, views.LOCATION_COLORS, {k: k for k in st.LOCATIONS},
                "time [s]", "flow [mL/s]", height=h_top),
            "wss": views.CurveFigure(
                "wss", st.LOCATIONS, views.LOCATION_COLORS, {k: k for k in st.LOCATIONS},
                "time [s]", "wall shear stress [dyn/cm²]", height=h),
            "wave": views.CurveFigure(
                "wave", tuple(views.WAVE_COLORS), views.WAVE_COLORS, views.WAVE_LABELS,
                "time [s]", "wave intensity [W/m²]", band=False, legend=True, height=h),
        }
        hd = 235
        self._distal = {
            "distal_pressure": views.DistalFigure("distal_pressure", "mean pressure [mmHg]",
                                                  height=hd, legend=True),
            "distal_flow": views.DistalFigure("distal_flow", "mean flow [mL/s] (log)",
                                              y_axis_type="log", height=hd),
            "distal_wss": views.DistalFigure("distal_wss", "mean WSS [dyn/cm²]", height=hd),
            "distal_cs": views.DistalFigure("distal_cs", "cyclic stretch [%]", height=hd),
        }
        self._distal_titles = {"distal_pressure": "Pressure", "distal_flow": "Flow",
                               "distal_wss": "Wall shear stress", "distal_cs": "Cyclic stretch"}
        self._sobol = views.SobolFigure([SOBOL_LABELS.get(n, n) for n in self._sur.names],
                                        height=h)
        self._schematic = views.NetworkSchematic(_NET, on_vessel=self._tap_vessel,
                                                 on_tree=self._tap_tree, height=h_top - 75)
        self._panes = {k: _bokeh(f.figure, h_top if k in ("pressure", "flow") else h)
                       for k, f in self._figs.items()}
        self._panes.update({k: _bokeh(f.figure, hd) for k, f in self._distal.items()})
        self._panes["sobol"] = _bokeh(self._sobol.figure, h)
        self._sobol_reason = _html("", sizing_mode="stretch_width", min_height=h - 20,
                                   css_classes=["sobol-reason"])
        self._sobol_slot = pn.Column(self._panes["sobol"], sizing_mode="stretch_width",
                                     margin=0)
        self._panes["network"] = _bokeh(self._schematic.figure, h_top - 75)

    def _build_layout(self):
        sec = lambda text: _html(f"<div class='sec'>{text}</div>",  # noqa: E731
                                 sizing_mode="stretch_width", margin=(10, 5, 2, 5))
        controls = pn.Column(
            sec("Surrogate model"), self._model_widget, self._model_help, self._model_note,
            sec("Scenario"), self._scenario_widget, self._scenario_text,
            sec("Parameters (Table 2 ranges)"), *self._slider_rows,
            sec("Boundary conditions"), *self._boundary_rows, self._boundary_note,
            sec("Compare"), pn.Row(self._pin_button, self._unpin_button, margin=0,
                                   sizing_mode="stretch_width"),
            self._download,
            sec("Check against the full solver"),
            pn.Row(self._verify_button, self._cancel_button, margin=0,
                   sizing_mode="stretch_width"),
            self._progress, self._verify_text, self._verify_alert,
            sizing_mode="stretch_width", margin=0)
        # a collapsible sidebar: beside the plots on a wide screen, above them (and folded
        # away with its header) on a narrow one
        sidebar = pn.Card(controls, title="Controls", collapsible=True,
                          sizing_mode="stretch_width",
                          styles={**_CARD, "flex": "1 1 300px", "max-width": "100%",
                                  "padding": "2px 4px"},
                          margin=(6, 6, 6, 6), css_classes=["sidebar"],
                          header_background="#eef2f7")
        self._sidebar = sidebar
        pickers = pn.FlexBox(self._vessel_widget, self._tree_widget, margin=(0, 0),
                             sizing_mode="stretch_width")
        help_ = self._help_panes
        top = _flex(
            _card("Network", "Tap a vessel, or a tree bed, to pick it.", pickers,
                  self._panes["network"], help_["network"], basis=380),
            _card("", "", self._panes["pressure"], help_["pressure"]),
            _card("", "", self._panes["flow"], help_["flow"]))
        self._sobol_sub = _html("", sizing_mode="stretch_width")
        middle = _flex(
            _card("", "", self._panes["wss"], help_["wss"]),
            _card("", "", self._panes["wave"], help_["wave"]),
            _card("", "", pn.Row(self._sensitivity_widget, margin=0), self._sobol_sub,
                  self._sobol_slot))
        self._distal_card_title = _html("", sizing_mode="stretch_width")
        distal = pn.Column(
            self._distal_card_title,
            _flex(*(pn.Column(self._panes[k], sizing_mode="stretch_width", margin=0,
                              styles={"flex": "1 1 260px", "min-width": "0"})
                    for k in self._distal)),
            help_["distal"], styles=_CARD, margin=(6, 6), sizing_mode="stretch_width")
        strip = pn.FlexBox(self._legend_pane,
                           _html("<div class='note' style='margin-top:7px'>Location for wave "
                                 "intensity, Sobol' bars, CS and WSS:</div>"),
                           self._location_widget, sizing_mode="stretch_width", margin=(0, 6))
        self._accuracy_pane = _html("", sizing_mode="stretch_width",
                                    css_classes=["accuracy"])
        accuracy = pn.Card(self._accuracy_pane, title="Surrogate accuracy on held-out solver runs",
                           collapsed=True, sizing_mode="stretch_width", margin=(6, 6))
        self._fit_card = pn.Card(
            self._fit_help, pn.FlexBox(self._fit_file, margin=0, sizing_mode="stretch_width"),
            pn.FlexBox(*self._fit_inputs.values(), self._fit_noise, margin=0,
                       sizing_mode="stretch_width"),
            pn.FlexBox(self._fit_values_button, self._fit_cancel_button, self._fit_map_button,
                       margin=0, sizing_mode="stretch_width"),
            self._fit_progress, self._fit_status, self._fit_plots, self._fit_table,
            self._fit_verdicts, title="Fit to measurements", collapsed=False,
            sizing_mode="stretch_width", margin=(6, 6), css_classes=["fit-card"],
            header_background="#eef2f7")
        main = pn.Column(self._url_alert, self._tour_card, self._readout_pane, strip, top,
                         middle, distal, self._fit_card, accuracy,
                         sizing_mode="stretch_width", margin=(4, 4),
                         styles={"flex": "1000 1 560px", "min-width": "0"},
                         css_classes=["main"])
        body = pn.FlexBox(sidebar, main, flex_wrap="wrap", align_items="flex-start",
                          sizing_mode="stretch_width", margin=0)
        return pn.Column(*self._page(self._header, body),
                         sizing_mode="stretch_width",
                         styles={"background": "#f3f5f8"},
                         margin=0, css_classes=["pulmo-dashboard"])

    def _page(self, *objects):
        extras = (self._history, self._paint_guard)
        return [*objects, *(c for c in extras if c is not None)]

    def _no_surrogate_layout(self):
        where = "assets/surrogates/<preset>/"
        alert = pn.pane.Alert(
            "**No surrogate is shipped yet.** The dashboard evaluates the PCE surrogates in "
            f"`{where}` (`corrected` or `reference`); build one with the ensemble and surrogate "
            "commands (see the README), then reload this page.", alert_type="danger",
            sizing_mode="stretch_width", css_classes=["url-alert"])
        header = _html(f"<div class='hdr'><div><h1>{TITLE}</h1></div></div>",
                       sizing_mode="stretch_width", margin=0)
        return pn.Column(header, alert, sizing_mode="stretch_width")

    # ------------------------------------------------------------------ callbacks

    def _predict(self) -> None:
        """The outputs the view shows, at the current inputs: the picked vessel's and the
        MPA's (the readout), the picked tree's; NaN elsewhere (a fifth of the cost of every
        output, which a slider move in a full room must not pay)."""
        view = {"vessel": tuple(sorted({0, self._k()})), "tree": (self._tree_index(),)}
        self._pred, self._err = self._predictor.predict_view(self.inputs(), view)

    @property
    def prediction_error(self):
        """Half-widths of the surrogate's 90 % error band at the current parameters (group ->
        ndarray), or None for a surrogate without an error model."""
        return self._full_prediction()[1]

    def readout_error(self) -> st.ReadoutError | None:
        """90 % half-widths of the readout numbers (None without an error model)."""
        if self._err is None:
            return None
        return st.compute_readout_error(self._pred, self._err, _VESSELS, _NET.la_outlets,
                                        self.vessel, self.location,
                                        cardiac_output=self.cardiac_output, la_exact=True)

    def _params_changed(self, *events) -> None:
        t0 = time.perf_counter()
        self._predict()
        match = st.match_scenario(self.inputs(), self._nominal(), self._bounds(),
                                  scenarios=self._scenarios())
        with pn.io.hold():
            if match != self.scenario:
                self._setting_scenario = True
                try:
                    self.scenario = match
                finally:
                    self._setting_scenario = False
            if self._solver_record is not None:
                self._stale_verification()
            self._draw_current()
            self._draw_readout()
            self._download.filename = self._csv_name()
            self._write_url()
        self._push()
        self.last_update_s = time.perf_counter() - t0
        self.update_times.append(self.last_update_s)

    def _scenario_changed(self, event) -> None:
        self._draw_scenario_text()
        if getattr(self, "_setting_scenario", False) or event.new == st.CUSTOM:
            self._write_url()
            return
        point = st.SCENARIOS[event.new].apply(self._nominal(), self._bounds())
        if not self.boundary_live:  # an 8-input surrogate: the boundary stays fixed
            point.update(st.boundary_nominal())
        self.param.update(**point)
        self._write_url()

    def _model_changed(self, event) -> None:
        self._sur = get_surrogate(event.new)
        self._predictor = get_predictor(event.new)
        bounds = self._bounds()
        for name in INPUTS:
            lo, hi = bounds[name]
            self._sliders[name].param.update(start=lo, end=hi)
        self._scenario_widget.options = self._scenario_options()
        self._set_boundary_widgets()
        self._solver_record = None
        self._verified_point = None
        self._verify_alert.visible = False
        self._predict()
        keys, self._pins, self._pin_keys = list(self._pin_keys), [], []
        for key in keys:  # the same points, predicted by the new surrogate
            self._add_pin(key)
        self._refresh_all()
        self._write_url()

    def _scenario_options(self) -> dict[str, str]:
        options = {s.label: key for key, s in self._scenarios().items()}
        options["Custom (edited)"] = st.CUSTOM
        return options

    def _set_boundary_widgets(self) -> None:
        """Boundary sliders live with a ten-input surrogate; else disabled at the shipped
        waveforms' values, with a plain note saying so."""
        live = self.boundary_live
        nominal = st.boundary_nominal()
        if not live:
            self.param.update(**nominal)
        for name in BOUNDARY_NAMES:
            self._sliders[name].disabled = not live
        if live:
            self._boundary_note.object = (
                "<div class='note'>This surrogate was trained with both boundary inputs over "
                "their priors: the sliders change the prediction. Cardiac output scales the "
                "measured inflow waveform; the wedge pressure shifts the left-atrial "
                "one.</div>")
        else:
            self._boundary_note.object = (
                f"<div class='note'>Fixed at {nominal['cardiac_output']:.2f} L/min and "
                f"{nominal['la_mean_pressure']:.1f} mmHg: the {escape(self.model)} surrogate "
                "was trained with the measured inflow and left-atrial waveforms only, so it "
                "cannot vary them (a ten-input surrogate can). Verify solves with the same "
                "fixed waveforms.</div>")

    def _vessel_changed(self, event) -> None:
        trees = _VESSEL_TREES[event.new]
        with pn.io.hold():
            if trees and self.tree not in trees:
                self.tree = trees[0]
            self._predict()
            self._schematic.show_vessel(event.new)
            self._draw_proximal_all()
            self._draw_sobol()
            self._draw_readout()
            self._write_url()
        self._push()

    def _tree_changed(self, event) -> None:
        with pn.io.hold():
            self._predict()
            self._schematic.show_tree(event.new)
            self._draw_distal_all()
            self._write_url()
        self._push()

    def _location_changed(self, event) -> None:
        with pn.io.hold():
            self._draw_wave()
            self._draw_sobol()
            self._draw_readout()
            self._write_url()
        self._push()

    def _sensitivity_changed(self, event) -> None:
        with pn.io.hold():
            self._draw_sobol()
            self._write_url()
        self._push()

    def _tap_vessel(self, name: str) -> None:
        self.vessel = name

    def _tap_tree(self, name: str) -> None:
        self.tree = name

    def _pin(self, event=None) -> None:
        """Pin the current point (at most :data:`app.state.MAX_PINS`, the oldest dropped)."""
        key = st.pin_key(self.inputs(), self._nominal(), self._bounds(), self._scenarios())
        if key in self._pin_keys:
            return
        self._add_pin(key)
        self._redraw_pins()
        self._write_url()

    def _unpin(self, event=None) -> None:
        self._clear_pins()
        self._redraw_pins()
        self._write_url()

    def _add_pin(self, key: str) -> None:
        fixed = [] if self.boundary_live else list(BOUNDARY_NAMES)
        point = st.pin_point(key, self._nominal(), self._bounds(), self._scenarios(), fixed)
        if point is None or key in self._pin_keys:
            return
        pred = self._predictor.predict(point)
        self._pins.append({"key": key, "label": st.pin_label(key, self._scenarios()),
                           "inputs": point, "pred": pred})
        self._pin_keys.append(key)
        del self._pins[:-st.MAX_PINS]
        del self._pin_keys[:-st.MAX_PINS]

    def _clear_pins(self) -> None:
        self._pins, self._pin_keys = [], []

    def _redraw_pins(self) -> None:
        self._unpin_button.disabled = not self._pins
        with pn.io.hold():
            self._draw_overlays()
            self._draw_readout()
            self._draw_legend()
        self._push()

    @property
    def pins(self) -> list[dict[str, Any]]:
        """The pinned points, oldest first: ``key`` (scenario key or ``name:value;...``, as
        in the URL), ``label``, ``inputs`` and ``pred`` (the surrogate's prediction)."""
        return list(self._pins)

    def _csv_name(self) -> str:
        return st.csv_filename(self.model, self.scenario, self.inputs(), self._nominal())

    def csv_text(self) -> str:
        """The current prediction as CSV text: a header with the surrogate, scenario and
        inputs, then the readout rows (``axis`` = ``readout``), then every output value
        (:func:`app.state.prediction_csv`)."""
        r = self.readout()
        header = {"source": f"pulmo-uq dashboard, {self.model} surrogate "
                            f"(degree {self._sur.degree})",
                  "scenario": self.scenario,
                  **{k: f"{v:.6g} {(SPECS[k] if k in SPECS else BOUNDARY_SPECS[k]).unit}"
                     for k, v in self.inputs().items()},
                  "haemodynamic class": st.classify_ph(r.mean, r.la_mean, r.pvr_wood)}
        return st.prediction_csv(self._full_prediction()[0], self._sur.layout, header,
                                 st.readout_rows(r))

    def _csv(self) -> io.StringIO:
        return io.StringIO(self.csv_text())

    # ------------------------------------------------------------------ verify

    async def _verify(self, event=None) -> None:
        """Run the full solver in the background queue and overlay its curves."""
        if self._job is not None:
            return
        point, preset = self.inputs(), st.solver_preset(self.model)
        try:
            future = self._queue.submit(self._solver, self._solver_inputs(), preset)
        except QueueFull as exc:
            self._verify_alert.param.update(object=f"**Solver busy.** {markdown_plain(exc)}.",
                                            alert_type="warning", visible=True)
            return
        job = {"future": future, "cancelled": False, "t0": time.perf_counter(),
               "kind": "solve"}
        self._job = job
        self._verify_button.disabled = True
        self._cancel_button.visible = True
        self._progress.visible = True
        self._verify_alert.visible = False
        try:
            result = await self._wait_job(job, lambda j: self._verify_status(j, preset))
            if job["cancelled"]:
                return
        except asyncio.CancelledError:
            return
        except Exception as exc:  # the solver's own errors arrive here from the worker
            self._verify_alert.param.update(
                object=(f"**The full solver failed** ({type(exc).__name__}): "
                        f"{markdown_plain(exc)}"),
                alert_type="danger", visible=True)
            self._verify_text.object = "<div class='note'>No solver curves to show.</div>"
        else:
            self._show_verification(result, point, preset)
        finally:
            if self._job is job:
                self._job = None
            self._reset_job_controls(self._verify_button, self._cancel_button, self._progress)

    def _verify_status(self, job: Mapping[str, Any], preset: str) -> None:
        elapsed = time.perf_counter() - job["t0"]
        ahead = self._queue.position(job["future"])
        if ahead:
            text = (f"The solver is busy: {ahead} run{'s' if ahead > 1 else ''} ahead of yours "
                    f"(at most {self._queue.max_workers} at once on this server). Waiting "
                    f"{elapsed:.1f} s…")
        else:
            text = f"Running the full solver ({preset} preset)… {elapsed:.1f} s"
        self._verify_text.object = f"<div class='note verify-elapsed'>{text}</div>"

    def _cancel(self, event=None) -> None:
        job = self._job
        if job is None:
            return
        self._job = None
        stopped = self._stop_job(job, self._verify_button, self._cancel_button, self._progress)
        self._verify_text.object = (
            "<div class='note'>Verification cancelled"
            + ("." if stopped else " (the solve already running finishes in the background; "
               "its result is discarded).") + "</div>")

    def _show_verification(self, result: Mapping[str, Any], point: Mapping[str, float],
                           preset: str) -> None:
        record = record_arrays(result)
        # compare with the surrogate at the point that was solved, even if sliders moved since
        if point != self.inputs():
            pred, band = self._predictor.predict_with_error(point)
        else:
            pred, band = self._full_prediction()
        errors = st.rms_errors(pred, record)
        inside = ""
        if band is not None:
            cover = st.band_coverage(pred, band, record)
            r_sol = st.compute_readout(record, _VESSELS, _NET.la_outlets)
            r_sur = st.compute_readout(pred, _VESSELS, _NET.la_outlets)
            e_sur = st.compute_readout_error(pred, band, _VESSELS, _NET.la_outlets)
            ok = abs(r_sol.mean - r_sur.mean) <= e_sur.mean
            inside = (f" The solver lies inside the surrogate's 90 % band at "
                      f"{100 * cover['all']:.0f} % of these outputs (pressure "
                      f"{100 * cover['pressure']:.0f} %, flow {100 * cover['flow']:.0f} %, WSS "
                      f"{100 * cover['wss']:.0f} %); mean PAP {r_sol.mean:.1f} mmHg vs "
                      f"{r_sur.mean:.1f} ± {e_sur.mean:.1f}: "
                      + ("**inside** the band." if ok else "**outside** the band."))
        elapsed = float(result.get("elapsed_s", time.perf_counter()))
        current = point == self.inputs() and preset == st.solver_preset(self.model)
        self._verify_alert.param.update(
            object=(f"**Full solver vs surrogate** ({preset} preset, solved in {elapsed:.1f} s; "
                    "all 27 vessels × 3 locations × 128 times): "
                    + st.format_errors(errors) + "." + inside
                    + ("" if current else " *Parameters changed during the run: curves not "
                       "overlaid.*")),
            alert_type="success" if current else "info", visible=True)
        self._verify_text.object = ("<div class='note'>Solver curves: black dashed. They are "
                                    "cleared when a parameter changes.</div>")
        if current:
            self._solver_record = record
            self._verified_point = dict(point)
            self.last_errors = errors
            with pn.io.hold():
                self._draw_overlays()
                self._draw_readout()
                self._draw_legend()
            self._push()

    def _stale_verification(self) -> None:
        self._solver_record = None
        self._verified_point = None
        self._verify_alert.alert_type = "light"
        text = self._verify_alert.object
        if not text.startswith("*Last verification"):
            self._verify_alert.object = "*Last verification, for earlier parameters:* " + text
        self._draw_overlays()
        self._draw_legend()

    # ------------------------------------------------------------------ drawing

    def _push(self) -> None:
        # in a notebook, in-place changes of Bokeh models need an explicit push
        if not _served():
            from panel.io.notebook import push_notebook

            push_notebook(*self._panes.values())

    def _refresh_all(self) -> None:
        with pn.io.hold():
            self._schematic.show_vessel(self.vessel)
            self._schematic.show_tree(self.tree)
            self._draw_header()
            self._draw_accuracy()
            self._draw_scenario_text()
            self._draw_proximal_all()
            self._draw_distal_all()
            self._draw_sobol()
            self._draw_readout()
            self._draw_legend()
        self._push()

    def _k(self) -> int:
        return _VESSELS.index(self.vessel)

    def _tree_index(self) -> int:
        return _TREES.index(self.tree)

    def _loc(self) -> int:
        return st.LOCATIONS.index(self.location)

    def _draw_current(self) -> None:
        k, t, pred, err = self._k(), self._time, self._pred, self._err
        for group in ("pressure", "flow", "wss"):
            self._figs[group].set_current(views.series_data(pred, group, k, t), fit=False)
            self._figs[group].set_error(views.error_band_data(pred, err, group, k, t)
                                        if err is not None else None)
        self._figs["wave"].set_current(views.wave_data(pred, k, self._loc(), t))
        j = self._tree_index()
        for group, fig in self._distal.items():
            fig.set_current(views.profile_data(pred, group, j, self._floor(group)),
                            fit=False)
            fig.set_error(views.profile_error_data(pred, err, group, j, self._floor(group))
                          if err is not None else None)

    @staticmethod
    def _floor(group: str) -> float | None:
        return 1e-6 if group == "distal_flow" else None

    def _draw_overlays(self) -> None:
        k, t, loc, j = self._k(), self._time, self._loc(), self._tree_index()
        preds = [p["pred"] for p in self._pins]
        data = self._solver_record
        for group in ("pressure", "flow", "wss"):
            fig = self._figs[group]
            fig.set_pinned([views.series_data(p, group, k, t) for p in preds])
            fig.set_solver(views.series_data(data, group, k, t) if data is not None else None)
        fig = self._figs["wave"]
        fig.set_pinned([views.wave_data(p, k, loc, t) for p in preds])
        fig.set_solver(views.wave_data(data, k, loc, t) if data is not None else None)
        for group, fig in self._distal.items():
            fig.set_pinned([views.profile_data(p, group, j, self._floor(group)) for p in preds])
            fig.set_solver(views.profile_data(data, group, j, self._floor(group))
                           if data is not None else None)

    def _draw_proximal_all(self) -> None:
        k, t = self._k(), self._time
        bands = _prior_bands(self.model)
        v, loc = self.vessel, self.location
        titles = {"pressure": f"Pressure at {v}", "flow": f"Flow at {v}",
                  "wss": f"Wall shear stress at {v}", "wave": f"Wave intensity at {v} ({loc})"}
        for group in ("pressure", "flow", "wss"):
            self._figs[group].set_band(views.prior_band_data(bands, group, k, t))
        for group, fig in self._figs.items():
            fig.set_title(titles[group])
        self._draw_current()
        self._draw_overlays()

    def _draw_wave(self) -> None:
        k, loc, t = self._k(), self._loc(), self._time
        fig = self._figs["wave"]
        fig.set_title(f"Wave intensity at {self.vessel} ({self.location})")
        fig.set_current(views.wave_data(self._pred, k, loc, t))
        fig.set_pinned([views.wave_data(p["pred"], k, loc, t) for p in self._pins])
        data = self._solver_record
        fig.set_solver(views.wave_data(data, k, loc, t) if data is not None else None)

    def _draw_distal_all(self) -> None:
        j = self._tree_index()
        bands = _prior_bands(self.model)
        vein = _NET.names[_NET.paired_vein[_NET.index(self.tree)]]
        for group, fig in self._distal.items():
            fig.set_band(views.profile_prior_band_data(bands, group, j, self._floor(group)))
            fig.set_title(self._distal_titles[group])
        self._distal_card_title.object = (
            f"<div class='card-title'>Structured tree {self.tree} → {vein}: alpha and beta "
            "pathways</div><div class='card-sub'>Time-mean values from the tree root through "
            "the capillary bed to the venous root (as in the paper's Fig. 8); the faint bands "
            "with dotted edges are the prior's 5–95 % range, the darker ones the surrogate's "
            "90 % error band.</div>")
        self._draw_current()
        self._draw_overlays()

    def sobol_reason(self) -> str | None:
        """Why the Sobol' chart of the picked quantity, vessel and location is empty, or
        None when it is not: an output that no input changes has no variance to share."""
        q, k, loc = self.sensitivity, self._k(), self._loc()
        sd = np.asarray(self._sur.sd[q][k, loc], dtype=float)
        mean = np.asarray(self._sur.mean[q][k, loc], dtype=float)
        if np.max(sd) > NO_VARIANCE * max(float(np.max(np.abs(mean))), 1e-12):
            return None
        if q == "flow" and self.vessel == "MPA" and self.location == "proximal":
            return ("Prescribed inflow: no variance. The flow into the MPA is the model's "
                    "inflow boundary condition, the same for every parameter value of this "
                    "surrogate, so there is nothing for the Sobol' indices to share out. Pick "
                    "another vessel or location" + ("." if self.boundary_live else
                                                     ", or use a surrogate with cardiac output "
                                                     "as an input."))
        if q == "pressure" and k in _NET.la_outlets and self.location == "proximal":
            return ("Prescribed left-atrial pressure: no variance. The pressure at the atrial "
                    "end of the large veins is the model's outlet boundary condition, the same "
                    "for every parameter value of this surrogate. Pick another location.")
        return (f"No variance: {st.SENSITIVITY_QUANTITIES[q][0]} at {self.vessel} "
                f"({self.location}) is the same for every input value of the prior, so there "
                "are no Sobol' indices to show.")

    def _draw_sobol(self) -> None:
        q = self.sensitivity
        first, total = _sensitivity(self.model, q, self.vessel)
        loc = self._loc()
        self._sobol.set_indices(first[:, loc], total[:, loc],
                                [SOBOL_LABELS.get(n, n) for n in self._sur.names])
        label = st.SENSITIVITY_QUANTITIES[q][0]
        self._sobol.set_title(f"Sobol' indices: {label} at {self.vessel} ({self.location})")
        how = ("generalized indices of the whole waveform over the cycle" if q != "cs"
               else "indices of the cyclic stretch")
        reason = self.sobol_reason()
        # the chart, or in its place the reason why it would be empty (a swap of the slot's
        # contents: toggling ``visible`` inside ``pn.io.hold`` was not reliable)
        self._sobol_reason.object = (f"<div class='notice notice-info sobol-reason'>"
                                     f"{escape(reason or '')}</div>")
        shown = self._panes["sobol"] if reason is None else self._sobol_reason
        if self._sobol_slot.objects != [shown]:
            self._sobol_slot.objects = [shown]
        ranges = "Table-2 ranges" + (" and boundary priors" if self.boundary_live else "")
        self._sobol_sub.object = (f"<div class='card-sub'>How much of the output's variation "
                                  f"over the {ranges} each input explains ({how}): dark bar "
                                  "= that input alone (first order S_i), light bar = with its "
                                  "interactions (total S_Ti).</div>")

    def pin_readouts(self) -> list[tuple[str, st.Readout]]:
        """``(label, readout)`` of each pin at the picked vessel and location."""
        out = []
        for pin in self._pins:
            b = pin["inputs"]
            out.append((pin["label"], st.compute_readout(
                pin["pred"], _VESSELS, _NET.la_outlets, self.vessel, self.location,
                cardiac_output=b["cardiac_output"], la_mean=b["la_mean_pressure"])))
        return out

    def _draw_readout(self) -> None:
        r = self.readout()
        e = self.readout_error()
        t = st.PH_THRESHOLDS

        def pm(value: float, half: float | None, fmt: str) -> str:
            if half is None:
                return format(value, fmt)
            return (f"{format(value, fmt)}<span class='pm' title='surrogate 90 % error band'>"
                    f" ± {format(half, fmt)}</span>")

        refs = [(f"pin {i + 1} ({escape(label)})", x, True)
                for i, (label, x) in enumerate(self.pin_readouts())]
        if self._solver_record is not None:
            refs.append(("solver", st.compute_readout(self._solver_record, _VESSELS,
                                                      _NET.la_outlets, self.vessel,
                                                      self.location), False))

        def card(label: str, plain: str, value: str, unit: str, get: Callable[[st.Readout], float],
                 fmt: str, cls: str, threshold: str = "", high: bool = False) -> str:
            extra = ""
            for name, x, diff in refs:
                d = get(r) - get(x)
                delta = f" <span class='delta'>(now {d:+{fmt}})</span>" if diff else ""
                extra += f"<div class='ref'>{name}: {format(get(x), fmt)}{delta}</div>"
            flag = " ro-high" if high else ""
            thr = f"<div class='thr'>{threshold}</div>" if threshold else ""
            return (f"<div class='ro {cls}{flag}'><div class='lbl'>{label}</div>"
                    f"<div class='plain'>{plain}</div><div class='val'>{value} "
                    f"<small>{unit}</small></div>{thr}{extra}</div>")

        where = f"{r.vessel}, {r.location}"
        cards = [
            card("Systolic / diastolic PAP", "pulmonary artery pressure, peak / low",
                 f"{pm(r.systolic, e and e.systolic, '.1f')} / "
                 f"{pm(r.diastolic, e and e.diastolic, '.1f')}", "mmHg",
                 lambda x: x.systolic, ".1f", "ro-pap"),
            card("Mean PAP", "average lung artery pressure", pm(r.mean, e and e.mean, ".1f"),
                 "mmHg", lambda x: x.mean, ".1f", "ro-mpap",
                 f"PH if &gt; {t['mpap']:.0f} mmHg", r.mean > t["mpap"]),
            card("Cardiac output", "blood pumped per minute", f"{r.cardiac_output:.2f}",
                 "L/min", lambda x: x.cardiac_output, ".2f", "ro-co",
                 "set by the inflow (boundary input)"),
            card("Wedge pressure", "left-atrial pressure", f"{r.la_mean:.1f}", "mmHg",
                 lambda x: x.la_mean, ".1f", "ro-lap",
                 f"post-capillary if &gt; {t['pawp']:.0f} mmHg", r.la_mean > t["pawp"]),
            card("PVR", "resistance of the lung vessels",
                 pm(r.pvr_wood, e and e.pvr_wood, ".2f"),
                 f"WU</small><small class='alt'>{_fmt(r.pvr_dyn)} dyn·s·cm⁻⁵",
                 lambda x: x.pvr_wood, ".2f", "ro-pvr",
                 f"(mPAP − wedge) / CO; &gt; {t['pvr']:.0f} WU: pre-capillary",
                 r.pvr_wood > t["pvr"]),
            card(f"Cyclic stretch · {where}", "how much the wall stretches per beat",
                 pm(r.cs, e and e.cs, ".2f"), "%", lambda x: x.cs, ".2f", "ro-cs"),
            card(f"Mean WSS · {where}", "friction of blood on the wall",
                 pm(r.mean_wss, e and e.mean_wss, ".2f"), "dyn/cm²", lambda x: x.mean_wss,
                 ".2f", "ro-wss"),
        ]
        verdict = st.classify_ph(r.mean, r.la_mean, r.pvr_wood)
        self._readout_pane.object = (
            f"<div class='ro-row'>{''.join(cards)}</div><div class='note ph-class'>"
            f"<b>Haemodynamic class: {verdict}</b> (thresholds of the {st.PH_SOURCE})</div>")

    def _draw_legend(self) -> None:
        items = [f"<span><span class='sw' style='border-color:{c}'></span>{k}</span>"
                 for k, c in views.LOCATION_COLORS.items()]
        items.append("<span><span class='band'></span>prior 5–95 % range</span>")
        if self._err is not None:
            items.append("<span><span class='band err'></span>surrogate 90 % error band</span>")
        for i, pin in enumerate(self._pins):
            color, dash = views.PIN_COLORS[i], views.PIN_DASHES[i]
            style = "dashed" if dash != "solid" else "solid"
            items.append(f"<span><span class='sw' style='border-top:3px {style} {color}'>"
                         f"</span>pin {i + 1}: {escape(pin['label'])}</span>")
        if self._solver_record is not None:
            items.append("<span><span class='sw' style='border-top:2px dashed #1a1a1a'></span>"
                         "full solver</span>")
        self._legend_pane.object = "<div class='legend'>" + "".join(items) + "</div>"

    def _draw_scenario_text(self) -> None:
        if self.scenario == st.CUSTOM:
            text = "Parameters edited by hand; pick a scenario to reset them."
        else:
            text = escape(st.SCENARIOS[self.scenario].description)
        self._scenario_text.object = f"<div class='note'>{text}</div>"

    def _draw_accuracy(self) -> None:
        self._accuracy_pane.object = st.accuracy_html(self._sur.metadata)

    def _draw_header(self) -> None:
        meta = self._sur.metadata
        badges = [f"<span class='badge'>{self.model} surrogate · PCE degree "
                  f"{self._sur.degree} · {meta.get('n_train', '?')} training runs</span>"]
        if meta.get("provisional"):
            badges.append("<span class='badge warn' title='Low-accuracy surrogate shipped "
                          "until the full ensemble is done'>provisional: check with "
                          "Verify</span>")
        self._header.object = (
            f"<div class='hdr'><div><h1>{TITLE}</h1><div class='sub'>Multiscale 1D model of "
            "the pulmonary arteries and veins joined by structured trees (Colebank &amp; "
            "Chesler) · instant answers from a polynomial-chaos surrogate</div></div>"
            f"<div style='display:flex;flex-wrap:wrap;gap:8px'>{''.join(badges)}</div></div>")
        if self._model_missing:
            miss = self._model_missing
            names = miss[0] if len(miss) == 1 else ", ".join(miss[:-1]) + " and " + miss[-1]
            self._model_note.object = (
                f"<div class='note'>The {escape(names)} surrogate"
                + (" is" if len(miss) == 1 else "s are") + " not shipped yet; "
                + ("it appears" if len(miss) == 1 else "each appears") + " here once it is.</div>")
        self._download.filename = self._csv_name()
