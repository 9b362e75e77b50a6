"""Plots of the dashboard: arrays -> Bokeh figures updated in place (no physics here).

Why Bokeh models rather than HoloViews elements: one slider move redraws nine plots, and the
budget for the whole server-side update is 50 ms. Re-rendering HoloViews overlays costs tens
of milliseconds per plot, while assigning new arrays to a ``ColumnDataSource`` costs well
under one; the figures are built once and only their sources change.

Two layers of functions:

* pure data functions (:func:`series_data`, :func:`band_data`, :func:`wave_data`,
  :func:`profile_data`, :func:`profile_band_data`, :func:`network_schematic`) that turn a
  prediction into plain column dictionaries (tested without a browser);
* small classes that own one figure and its sources (:class:`CurveFigure`,
  :class:`SobolFigure`, :class:`NetworkSchematic`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from bokeh.models import (
    BasicTicker,
    ColumnDataSource,
    FactorRange,
    FixedTicker,
    HoverTool,
    Legend,
    LegendItem,
    Range1d,
    Span,
    TapTool,
)
from bokeh.plotting import figure
from bokeh.transform import dodge

from model.labels import WAVE_COLOURS, WAVE_NAMES

from .state import LOCATIONS

__all__ = [
    "LOCATION_COLORS",
    "PATHWAY_COLORS",
    "WAVE_COLORS",
    "CurveFigure",
    "IntervalFigure",
    "NetworkSchematic",
    "PredictiveFigure",
    "SobolFigure",
    "band_data",
    "network_schematic",
    "profile_band_data",
    "profile_data",
    "profile_x",
    "series_data",
    "wave_data",
]

# Okabe-Ito colours (distinguishable with colour-vision deficiency).
LOCATION_COLORS = {"proximal": "#0072B2", "mid": "#E69F00", "distal": "#009E73"}
PATHWAY_COLORS = {"alpha": "#0072B2", "beta": "#D55E00"}
#: The wave-type colours and names of the figures (``model.labels``).
WAVE_COLORS, WAVE_LABELS = WAVE_COLOURS, WAVE_NAMES
ARTERY_COLOR, VEIN_COLOR, TREE_COLOR, PICK_COLOR = "#3b6fb6", "#c0392b", "#8e6bb5", "#f5a623"
PIN_COLOR, SOLVER_COLOR = "#9a9a9a", "#1a1a1a"
#: Pins 1, 2, 3: grey shades and dashes (the current curves keep the colours).
PIN_COLORS = ("#8c8c8c", "#6b4f9e", "#a0522d")
PIN_DASHES = ("solid", "dashdot", "dotted")

_FONT = "Inter, 'Segoe UI', Helvetica, Arial, sans-serif"


# --------------------------------------------------------------------------- data


def series_data(outputs: Mapping[str, np.ndarray], group: str, vessel: int,
                time: np.ndarray) -> dict[str, np.ndarray]:
    """Columns ``x`` (time [s]) and one per location of a (vessel, location, time) group."""
    arr = outputs[group][vessel]
    data = {"x": time}
    for i, loc in enumerate(LOCATIONS):
        data[loc] = arr[i]
    return data


def band_data(mean: Mapping[str, np.ndarray], sd: Mapping[str, np.ndarray], group: str,
              vessel: int, time: np.ndarray) -> dict[str, np.ndarray]:
    """Columns ``x`` and ``<location>_lo`` / ``_hi``: prior mean -/+ one standard deviation."""
    m, s = mean[group][vessel], sd[group][vessel]
    data = {"x": time}
    for i, loc in enumerate(LOCATIONS):
        data[f"{loc}_lo"] = m[i] - s[i]
        data[f"{loc}_hi"] = m[i] + s[i]
    return data


def prior_band_data(bands: Mapping[str, tuple[np.ndarray, np.ndarray]], group: str,
                    vessel: int, time: np.ndarray) -> dict[str, np.ndarray]:
    """Columns ``x`` and ``<location>_lo`` / ``_hi``: the prior's 5-95 % quantiles
    (:func:`app.evaluator.prior_bands`) of a (vessel, location, time) group."""
    lo, hi = bands[group]
    data = {"x": time}
    for i, loc in enumerate(LOCATIONS):
        data[f"{loc}_lo"], data[f"{loc}_hi"] = lo[vessel, i], hi[vessel, i]
    return data


def profile_prior_band_data(bands: Mapping[str, tuple[np.ndarray, np.ndarray]], group: str,
                            tree: int, floor: float | None = None) -> dict[str, np.ndarray]:
    """Columns ``x``, ``alpha_lo``/``_hi`` and ``beta_lo``/``_hi``: the prior's 5-95 %
    quantiles of a distal profile (the lower edge at least ``floor``, for log axes)."""
    lo, hi = bands[group]
    data = {"x": profile_x(lo.shape[-1])}
    for w, pathway in enumerate(("alpha", "beta")):
        a = np.concatenate([lo[tree, 0, w], lo[tree, 1, w]])
        b = np.concatenate([hi[tree, 0, w], hi[tree, 1, w]])
        data[f"{pathway}_lo"] = a if floor is None else np.maximum(a, floor)
        data[f"{pathway}_hi"] = b if floor is None else np.maximum(b, floor)
    return data


def error_band_data(outputs: Mapping[str, np.ndarray], errors: Mapping[str, np.ndarray],
                    group: str, vessel: int, time: np.ndarray) -> dict[str, np.ndarray]:
    """Columns ``x`` and ``<location>_lo`` / ``_hi``: the surrogate's own 90 % error band
    (prediction -/+ its half-width) around the current curves of a proximal group."""
    return band_data(outputs, errors, group, vessel, time)


def profile_error_data(outputs: Mapping[str, np.ndarray], errors: Mapping[str, np.ndarray],
                       group: str, tree: int, floor: float | None = None
                       ) -> dict[str, np.ndarray]:
    """Columns ``x``, ``alpha_lo``/``_hi``, ``beta_lo``/``_hi``: the 90 % error band of a
    distal profile (the lower edge clipped at ``floor`` for logarithmic axes)."""
    y, e = outputs[group][tree], errors[group][tree]
    data = {"x": profile_x(y.shape[-1])}
    for w, pathway in enumerate(("alpha", "beta")):
        mu = np.concatenate([y[0, w], y[1, w]])
        half = np.concatenate([e[0, w], e[1, w]])
        lo = mu - half
        data[f"{pathway}_lo"] = lo if floor is None else np.maximum(lo, floor)
        data[f"{pathway}_hi"] = mu + half
    return data


def wave_data(outputs: Mapping[str, np.ndarray], vessel: int, location: int,
              time: np.ndarray) -> dict[str, np.ndarray]:
    """Columns ``x`` (interval mid-times [s]) and ``fcw``, ``fdw``, ``bcw``, ``bdw`` [W/m^2]."""
    data = {"x": 0.5 * (time[:-1] + time[1:])}
    for key in WAVE_COLORS:
        data[key] = outputs[key][vessel, location]
    return data


def profile_x(points: int) -> np.ndarray:
    """Abscissa of a two-sided distal profile: 0..1 along the arteries, 1..2 along the veins.

    The arterial profile runs from the tree root (0) to the smallest artery (1); the venous
    one (stored from the smallest vein to the root) continues from 1 to the venous root (2),
    so a curve reads artery root -> capillaries -> vein root as in the paper's Fig. 8.
    """
    xi = np.linspace(0.0, 1.0, points)
    return np.concatenate([xi, 1.0 + xi])


def profile_data(outputs: Mapping[str, np.ndarray], group: str, tree: int,
                 floor: float | None = None) -> dict[str, np.ndarray]:
    """Columns ``x`` (:func:`profile_x`), ``alpha`` and ``beta`` of a distal group.

    ``floor`` clips values from below (for logarithmic axes).
    """
    arr = outputs[group][tree]  # (side, pathway, point)
    data = {"x": profile_x(arr.shape[-1])}
    for w, pathway in enumerate(("alpha", "beta")):
        y = np.concatenate([arr[0, w], arr[1, w]])
        data[pathway] = y if floor is None else np.maximum(y, floor)
    return data


def profile_band_data(mean: Mapping[str, np.ndarray], sd: Mapping[str, np.ndarray],
                      group: str, tree: int, log: bool = False) -> dict[str, np.ndarray]:
    """Columns ``x``, ``alpha_lo``/``_hi`` and ``beta_lo``/``_hi``: prior mean -/+ 1 sd.

    With ``log`` (for logarithmic axes, where ``mean - sd`` may be negative) the lower edge
    is ``mean / (1 + sd / mean)``, the mirror image of ``mean + sd`` on a log scale to first
    order.
    """
    m, s = mean[group][tree], sd[group][tree]
    data = {"x": profile_x(m.shape[-1])}
    for w, pathway in enumerate(("alpha", "beta")):
        mu = np.concatenate([m[0, w], m[1, w]])
        sigma = np.concatenate([s[0, w], s[1, w]])
        if log:
            mu = np.maximum(mu, np.finfo(float).tiny)
            lo, hi = mu / (1.0 + sigma / mu), mu + sigma
        else:
            lo, hi = mu - sigma, mu + sigma
        data[f"{pathway}_lo"], data[f"{pathway}_hi"] = lo, hi
    return data


def _empty(columns: Sequence[str]) -> dict[str, np.ndarray]:
    return {c: np.zeros(0) for c in columns}


# --------------------------------------------------------------------------- styling


def _style(fig, x_label: str, y_label: str) -> None:
    fig.title.text_font_size = "13px"
    fig.title.text_font = _FONT
    fig.title.text_color = "#1f2d3d"
    fig.title.text_font_style = "bold"
    for axis in (fig.xaxis, fig.yaxis):
        axis.axis_label_text_font_size = "12px"
        axis.axis_label_text_font_style = "normal"
        axis.axis_label_text_font = _FONT
        axis.major_label_text_font_size = "11px"
        axis.axis_line_color = "#9aa5b1"
        axis.major_tick_line_color = "#9aa5b1"
        axis.minor_tick_line_color = None
    fig.xaxis.axis_label = x_label
    fig.yaxis.axis_label = y_label
    fig.xgrid.grid_line_color = "#eef1f4"
    fig.ygrid.grid_line_color = "#eef1f4"
    fig.outline_line_color = None
    fig.toolbar.logo = None
    fig.toolbar.autohide = True
    fig.min_border_left = 60
    fig.min_border_right = 16


# --------------------------------------------------------------------------- figures


def _same(old: Any, new: Any) -> bool:
    """Whether a column's new value equals the one the browser has (lists of arrays too)."""
    if old is new:
        return True
    if isinstance(new, np.ndarray) or isinstance(old, np.ndarray):
        return (isinstance(old, np.ndarray) and isinstance(new, np.ndarray)
                and old.shape == new.shape and bool(np.array_equal(old, new)))
    if isinstance(new, list | tuple) and isinstance(old, list | tuple):
        return len(old) == len(new) and all(_same(a, b) for a, b in zip(old, new, strict=True))
    return bool(old == new)


def update_source(source: ColumnDataSource, data: dict[str, Any]) -> None:
    """Set a source's columns, sending the browser only those that changed.

    A slider move changes the curves' y values but not their x axis, colours or labels:
    sending those again cost a full room's server a third of its time in serialisation,
    and the browser as much in decoding. A new set of columns replaces the data whole.
    """
    old = source.data
    if set(old) != set(data):
        source.data = data
        return
    changed = {k: v for k, v in data.items() if not _same(old[k], v)}
    if changed:
        lengths = {len(v) for v in data.values()}
        if len(lengths) > 1:  # columns of unequal lengths: not a valid source
            raise ValueError(f"columns of unequal lengths: {sorted(lengths)}")
        source.data.update(changed)


#: Smallest share of the y range the curves fill before the axis is refitted.
Y_FILL = 0.6

#: Padding of a refitted y range on each side, as a share of the curves' span.
Y_PADDING = 0.05


def _set_range(rng: Range1d, start: float, end: float) -> None:
    """Set a range and the values its Reset tool returns to, sending only changes."""
    if rng.start != start or rng.end != end:
        rng.update(start=start, end=end, reset_start=start, reset_end=end)


def _user_moved(rng: Range1d) -> bool:
    """Whether the user has zoomed or panned the range away from its last fitted values
    (Reset brings it back to them)."""
    return rng.reset_start is not None and (rng.start, rng.end) != (rng.reset_start,
                                                                     rng.reset_end)


class CurveFigure:
    """A figure with four layers of the same curves: prior band, pinned, solver, current.

    Each layer is a single Bokeh renderer (``patches`` for the bands, ``multi_line`` for the
    curves) rather than one per curve: the browser's cost of repainting a plot grows with
    the number of renderers (each one's styles are looked up on every paint), and a slider
    move repaints nine plots.

    Parameters
    ----------
    name : str
        Prefix of the Bokeh model names (``fig-<name>``, ``cds-<name>-current``, ...), which
        the browser tests and the benchmark look up.
    keys : sequence of str
        Names of the curves (e.g. the three locations), in drawing order.
    colors, labels : mapping key -> str
        Line colour and legend label per key.
    x_label, y_label : str
        Axis labels with units.
    band : bool
        Draw the prior mean -/+ 1 sd band of each key (``<key>_lo``, ``<key>_hi``).
    legend : bool
        Add a legend of the keys (inside, top right).
    y_axis_type : {'linear', 'log'}
    height : int
        Plot height. [px]
    dashes : mapping key -> str, optional
        Line dash of the current curve per key (default solid).

    Notes
    -----
    The ``set_*`` methods take column dictionaries (``x`` and one array per key, or
    ``<key>_lo``/``_hi`` for bands); :meth:`values` gives them back.
    """

    def __init__(self, name: str, keys: Sequence[str], colors: Mapping[str, str],
                 labels: Mapping[str, str], x_label: str, y_label: str, *, band: bool = True,
                 legend: bool = False, y_axis_type: str = "linear", height: int = 270,
                 dashes: Mapping[str, str] | None = None):
        self.keys = tuple(keys)
        self._colors = [colors[k] for k in self.keys]
        self._labels = [labels[k] for k in self.keys]
        dashes = dict(dashes or {})
        self._dashes = [dashes.get(k, "solid") for k in self.keys]
        # Ranges are fitted here, on the server (:meth:`fit_ranges`), not by a DataRange1d in
        # the browser: a browser-side range is recomputed on every paint and each new value
        # is sent back to the server, for every plot and every slider move.
        self._log = y_axis_type == "log"
        self._fit_x = True
        fig = figure(name=f"fig-{name}", height=height, sizing_mode="stretch_width",
                     tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll=None,
                     y_axis_type=y_axis_type, title="", x_range=Range1d(0.0, 1.0),
                     y_range=Range1d(1.0, 10.0) if self._log else Range1d(0.0, 1.0))
        _style(fig, x_label, y_label)
        self.band = None
        band_renderers = []
        if band:
            # the prior's 5-95 % range: a faint fill with dotted edges, behind everything, and
            # left out of the automatic y range so that it never squashes the curves
            self.band = ColumnDataSource(self._empty_band(), name=f"cds-{name}-band")
            band_renderers.append(fig.patches(
                "xs", "ys", source=self.band, fill_color="color", fill_alpha=0.06,
                line_color="color", line_alpha=0.35, line_dash="dotted", line_width=1))
        # the surrogate's own 90 % error band around the current curves
        self.error = ColumnDataSource(self._empty_band(), name=f"cds-{name}-error")
        self._error_patches = fig.patches("xs", "ys", source=self.error, fill_color="color",
                                          fill_alpha=0.28, line_color=None, visible=False)
        self.pinned = ColumnDataSource(self._empty(), name=f"cds-{name}-pinned")
        self._pinned_lines = fig.multi_line("xs", "ys", source=self.pinned, line_color="color",
                                            line_dash={"field": "dash"}, line_width=2.2,
                                            line_alpha=0.85, visible=False)
        self.current = ColumnDataSource(self._empty(), name=f"cds-{name}-current")
        lines = fig.multi_line("xs", "ys", source=self.current, line_color="color",
                               line_width=2.4, line_dash={"field": "dash"})
        self.solver = ColumnDataSource(self._empty(), name=f"cds-{name}-solver")
        self._solver_lines = fig.multi_line("xs", "ys", source=self.solver,
                                            line_color=SOLVER_COLOR, line_width=1.6,
                                            line_dash="dashed", visible=False)
        fig.add_tools(HoverTool(renderers=[lines], tooltips=[
            ("", "@label"), ("x", "$x{0.000}"), ("y", "$y{0.000}")]))
        if legend:
            items = [LegendItem(label=lab, renderers=[lines], index=i)
                     for i, lab in enumerate(self._labels)]
            leg = Legend(items=items, location="top_right", label_text_font_size="11px",
                         background_fill_alpha=0.7, border_line_color=None, spacing=0,
                         padding=4, glyph_width=18, label_height=14, glyph_height=12)
            fig.add_layout(leg)
        self.figure = fig
        self.set_current(None)

    def _empty(self) -> dict[str, list]:
        return {"xs": [], "ys": [], "color": [], "label": [], "dash": []}

    def _empty_band(self) -> dict[str, list]:
        return {"xs": [], "ys": [], "color": []}

    def _lines(self, data: Mapping[str, np.ndarray] | None) -> dict[str, list]:
        if data is None:
            return self._empty()
        x = np.asarray(data["x"])
        return {"xs": [x] * len(self.keys), "ys": [np.asarray(data[k]) for k in self.keys],
                "color": self._colors, "label": self._labels, "dash": self._dashes}

    def values(self, layer: str = "current", index: int = 0) -> dict[str, np.ndarray]:
        """The columns of a layer as given to ``set_<layer>`` (``x`` and one per key);
        ``index`` picks the pin of the pinned layer."""
        data = getattr(self, layer).data
        if layer in ("band", "error"):
            out: dict[str, np.ndarray] = {}
            for k, xs, ys in zip(self.keys, data["xs"], data["ys"], strict=False):
                n = len(xs) // 2
                out["x"] = np.asarray(xs[:n])
                out[f"{k}_lo"], out[f"{k}_hi"] = np.asarray(ys[:n]), np.asarray(ys[n:][::-1])
            return out
        n = len(self.keys)
        if len(data["xs"]) < n * (index + 1):
            return {"x": np.zeros(0)}
        ys = data["ys"][n * index:n * (index + 1)]
        return {"x": np.asarray(data["xs"][n * index]),
                **{k: np.asarray(y) for k, y in zip(self.keys, ys, strict=True)}}

    def set_title(self, text: str) -> None:
        self.figure.title.text = text

    def set_current(self, data: Mapping[str, np.ndarray] | None, *, fit: bool = True) -> None:
        """The current curves; ``fit=False`` when :meth:`set_error` follows (it fits)."""
        update_source(self.current, self._lines(data))
        if fit:
            self.fit_ranges()

    def set_band(self, data: Mapping[str, np.ndarray] | None) -> None:
        if self.band is None:
            return
        if data is None:
            self.band.data = self._empty_band()
            return
        x = np.asarray(data["x"])
        xs = [np.concatenate([x, x[::-1]])] * len(self.keys)
        ys = [np.concatenate([data[f"{k}_lo"], np.asarray(data[f"{k}_hi"])[::-1]])
              for k in self.keys]
        self.band.data = {"xs": xs, "ys": ys, "color": self._colors}

    def set_error(self, data: Mapping[str, np.ndarray] | None) -> None:
        """The current curves' 90 % error band (``<key>_lo``/``_hi``), or None to hide it."""
        if data is None:
            if len(self.error.data["xs"]):
                self.error.data = self._empty_band()
            self._error_patches.visible = False
            self.fit_ranges()
            return
        x = np.asarray(data["x"])
        xs = [np.concatenate([x, x[::-1]])] * len(self.keys)
        ys = [np.concatenate([data[f"{k}_lo"], np.asarray(data[f"{k}_hi"])[::-1]])
              for k in self.keys]
        update_source(self.error, {"xs": xs, "ys": ys, "color": self._colors})
        if not self._error_patches.visible:
            self._error_patches.visible = True
        self.fit_ranges()

    def set_pinned(self, data: Mapping[str, np.ndarray] | Sequence[Mapping[str, np.ndarray]]
                   | None) -> None:
        """Curves of one pin, or of several (a list, oldest first; each pin its own dash)."""
        pins = [] if data is None else ([data] if isinstance(data, Mapping) else list(data))
        if not pins:
            self._set_layer(self.pinned, self._pinned_lines, None)
            return
        out = self._empty()
        for i, pin in enumerate(pins):
            lines = self._lines(pin)
            n = len(lines["xs"])
            out["xs"] += lines["xs"]
            out["ys"] += lines["ys"]
            out["color"] += [PIN_COLORS[i % len(PIN_COLORS)]] * n
            out["label"] += [f"pin {i + 1}: {lab}" for lab in lines["label"]]
            out["dash"] += [PIN_DASHES[i % len(PIN_DASHES)]] * n
        self.pinned.data = out
        self._pinned_lines.visible = True
        self.fit_ranges()

    def set_solver(self, data: Mapping[str, np.ndarray] | None) -> None:
        self._set_layer(self.solver, self._solver_lines, data)

    def _set_layer(self, source, renderer, data) -> None:
        # hidden while empty: Bokeh skips invisible renderers when it paints
        if data is not None or len(source.data["xs"]):
            source.data = self._lines(data)
        if renderer.visible != (data is not None):
            renderer.visible = data is not None
        self.fit_ranges()

    def fit_ranges(self) -> None:
        """Fit the axes to the visible curves and error band (the prior band is left out:
        it cannot squash the curves).

        The y axis keeps its range while the curves stay inside it and fill at least
        :data:`Y_FILL` of it (on a log axis, of its decades), so that a small slider move
        shows the curve moving against fixed axes; otherwise it is refitted with
        :data:`Y_PADDING` of the span on each side. The x axis spans the curves' x values.
        An axis the user has zoomed or panned is left alone until Reset.
        """
        ys, xs = [], []
        for source, renderer in ((self.current, None), (self.error, self._error_patches),
                                 (self.pinned, self._pinned_lines),
                                 (self.solver, self._solver_lines)):
            if renderer is not None and not renderer.visible:
                continue
            ys += [np.asarray(v, dtype=float).ravel() for v in source.data["ys"]]
            xs += [np.asarray(v, dtype=float).ravel() for v in source.data["xs"]]
        if self._fit_x and not _user_moved(self.figure.x_range):
            x = np.concatenate(xs) if xs else np.zeros(0)
            x = x[np.isfinite(x)]
            if x.size and x.max() > x.min():
                _set_range(self.figure.x_range, float(x.min()), float(x.max()))
        if _user_moved(self.figure.y_range):
            return
        y = np.concatenate(ys) if ys else np.zeros(0)
        y = y[np.isfinite(y) & (y > 0)] if self._log else y[np.isfinite(y)]
        if not y.size:
            return
        to = np.log10 if self._log else (lambda v: v)
        lo, hi = float(to(y.min())), float(to(y.max()))
        rng = self.figure.y_range
        start, end = (to(rng.start), to(rng.end)) if (
            not self._log or min(rng.start, rng.end) > 0) else (np.nan, np.nan)
        if start <= lo and hi <= end and hi - lo >= Y_FILL * (end - start):
            return
        span = hi - lo if hi > lo else max(abs(hi) * 0.1, 1e-12 if not self._log else 0.05)
        lo, hi = lo - Y_PADDING * span, hi + Y_PADDING * span
        back = (lambda v: 10.0 ** v) if self._log else (lambda v: v)
        _set_range(rng, float(back(lo)), float(back(hi)))


class DistalFigure(CurveFigure):
    """A :class:`CurveFigure` of the alpha and beta pathways of one structured tree.

    The x axis runs artery root (0) -> capillaries (1) -> vein root (2), with a dotted line
    at the capillary bed (:func:`profile_x`).
    """

    def __init__(self, name: str, y_label: str, *, y_axis_type: str = "linear",
                 height: int = 250, legend: bool = False):
        super().__init__(name, ("alpha", "beta"), PATHWAY_COLORS,
                         {"alpha": "alpha pathway", "beta": "beta pathway"}, "", y_label,
                         legend=legend, y_axis_type=y_axis_type, height=height)
        fig = self.figure
        self._fit_x = False
        fig.x_range = Range1d(0.0, 2.0)
        fig.xaxis.ticker = FixedTicker(ticks=[0.0, 0.5, 1.0, 1.5, 2.0])
        fig.xaxis.major_label_overrides = {0: "artery root", 0.5: "arteries",
                                           1: "capillaries", 1.5: "veins", 2: "vein root"}
        fig.xaxis.major_label_text_font_size = "10px"
        fig.add_layout(Span(location=1.0, dimension="height", line_dash="dotted",
                            line_color="#555555", line_width=1.2))


class SobolFigure:
    """First-order and total Sobol' indices of the eight parameters as grouped bars."""

    def __init__(self, names: Sequence[str], height: int = 270):
        self.names = list(names)
        fig = figure(name="fig-sobol", height=height, sizing_mode="stretch_width",
                     x_range=FactorRange(*self.names), y_range=Range1d(0.0, 1.05),
                     tools="save", title="")
        _style(fig, "parameter", "Sobol' index [-]")
        self.source = ColumnDataSource({"name": self.names, "first": np.zeros(len(names)),
                                        "total": np.zeros(len(names))}, name="cds-sobol")
        first = fig.vbar(x=dodge("name", -0.19, range=fig.x_range), top="first", width=0.36,
                         source=self.source, color="#0072B2")
        total = fig.vbar(x=dodge("name", 0.19, range=fig.x_range), top="total", width=0.36,
                         source=self.source, color="#56B4E9")
        fig.add_tools(HoverTool(renderers=[first, total], tooltips=[
            ("parameter", "@name"), ("first order", "@first{0.000}"),
            ("total", "@total{0.000}")]))
        leg = Legend(items=[LegendItem(label="first order S_i", renderers=[first]),
                            LegendItem(label="total S_Ti", renderers=[total])],
                     location="top_right", label_text_font_size="11px", border_line_color=None,
                     background_fill_alpha=0.7, padding=4, spacing=0, label_height=14)
        fig.add_layout(leg)
        fig.xgrid.grid_line_color = None
        fig.xaxis.major_label_text_font_size = "11px"
        self.figure = fig

    def set_title(self, text: str) -> None:
        self.figure.title.text = text

    def set_indices(self, first: np.ndarray, total: np.ndarray,
                    names: Sequence[str] | None = None) -> None:
        """Bars of the inputs ``names`` (default as built; a surrogate with other inputs
        changes them)."""
        if names is not None and list(names) != self.names:
            self.names = list(names)
            self.figure.x_range.factors = self.names
        self.source.data = {"name": self.names, "first": np.clip(first, 0.0, 1.0),
                            "total": np.clip(total, 0.0, 1.0)}


# --------------------------------------------------------------------------- schematic


def network_schematic(names: Sequence[str], is_vein: Sequence[bool], parent: Sequence[int],
                      daughters: np.ndarray, paired_vein: Sequence[int]) -> dict:
    """Positions of a left-to-right schematic of the network (RV -> arteries -> trees -> LA).

    Arteries are placed by generation from the MPA (x = 0..1, 1..2, ...), their terminal
    branches end at the structured-tree beds, and veins mirror them from the beds to the left
    atrium. Each vessel is a horizontal segment at the mean height of the trees it feeds or
    drains; vertical connectors join parents to daughters.

    Returns
    -------
    dict
        ``segments`` (columns x0, y0, x1, y1, xm, ym, name, kind), ``connectors`` (x0, y0,
        x1, y1, kind), ``beds`` (x, y, tree, vein), ``bounds`` ((xmin, xmax), (ymin, ymax)),
        ``inlet`` and ``outlet`` (x, y) of the RV and LA labels.
    """
    names = list(names)
    n = len(names)
    is_vein = np.asarray(is_vein, dtype=bool)
    parent = np.asarray(parent)
    paired = np.asarray(paired_vein)
    # leaves in depth-first order from the MPA (keeps each lung together)
    roots = [i for i in range(n) if parent[i] < 0 and not is_vein[i]]
    order: list[int] = []

    def walk(v: int) -> None:
        kids = [int(d) for d in daughters[v] if d >= 0]
        if not kids:
            order.append(v)
        for d in kids:
            walk(d)

    for r in roots:
        walk(r)
    leaves = [v for v in order if paired[v] >= 0]
    gap = 0.6  # extra space between the two lungs (names start with L / R)
    y_leaf: dict[int, float] = {}
    y = 0.0
    for i, v in enumerate(leaves):
        if i > 0 and names[v][0] != names[leaves[i - 1]][0]:
            y -= gap
        y_leaf[v] = y
        y -= 1.0
    depth = np.zeros(n, dtype=int)
    for v in range(n):
        d, p = 0, parent[v]
        while p >= 0:
            d, p = d + 1, parent[p]
        depth[v] = d
    art_levels = int(depth[~is_vein].max()) + 1
    vein_levels = int(depth[is_vein].max()) + 1 if is_vein.any() else 0
    x_bed = float(art_levels) + 0.5
    x_la = x_bed + 0.5 + vein_levels
    heights: dict[int, list[float]] = {v: [] for v in range(n)}
    for a in leaves:
        for start in (a, int(paired[a])):
            v = start
            while v >= 0:
                heights[v].append(y_leaf[a])
                v = int(parent[v])
    seg = {k: [] for k in ("x0", "y0", "x1", "y1", "xm", "ym", "name", "kind")}
    yv = {v: float(np.mean(heights[v])) if heights[v] else 0.0 for v in range(n)}
    for v in range(n):
        if is_vein[v]:
            x0, x1 = x_la - depth[v], x_la - depth[v] - 1
        else:
            x0, x1 = float(depth[v]), float(depth[v] + 1)
        for k, val in zip(("x0", "y0", "x1", "y1", "xm", "ym", "name", "kind"),
                          (x0, yv[v], x1, yv[v], 0.5 * (x0 + x1), yv[v], names[v],
                           "vein" if is_vein[v] else "artery"), strict=True):
            seg[k].append(val)
    con = {k: [] for k in ("x0", "y0", "x1", "y1", "kind")}
    for v in range(n):
        kids = [int(d) for d in daughters[v] if d >= 0]
        if not kids:
            continue
        x = seg["x1"][v]
        ys = [yv[d] for d in kids] + [yv[v]]
        for k, val in zip(("x0", "y0", "x1", "y1", "kind"),
                          (x, min(ys), x, max(ys), seg["kind"][v]), strict=True):
            con[k].append(val)
    la_veins = [v for v in range(n) if is_vein[v] and parent[v] < 0]
    if la_veins:
        ys = [yv[v] for v in la_veins]
        for k, val in zip(("x0", "y0", "x1", "y1", "kind"),
                          (x_la, min(ys), x_la, max(ys), "vein"), strict=True):
            con[k].append(val)
    beds = {"x": [x_bed] * len(leaves), "y": [y_leaf[a] for a in leaves],
            "tree": [names[a] for a in leaves], "vein": [names[int(paired[a])] for a in leaves]}
    ys_all = list(y_leaf.values())
    y_mid = float(np.mean(ys_all))
    return {
        "segments": seg, "connectors": con, "beds": beds,
        "bounds": ((-0.75, x_la + 0.75), (min(ys_all) - 0.6, max(ys_all) + 1.1)),
        "inlet": (-0.35, yv[roots[0]] if roots else y_mid),
        "outlet": (x_la + 0.35, float(np.mean([yv[v] for v in la_veins])) if la_veins
                   else y_mid),
        "x_bed": x_bed,
    }


class NetworkSchematic:
    """Clickable schematic of the 27 vessels and 8 structured trees.

    Tapping a vessel calls ``on_vessel(name)``; tapping a tree bed calls ``on_tree(name)``.
    :meth:`show_vessel` and :meth:`show_tree` highlight a pick made elsewhere.
    """

    def __init__(self, network, on_vessel: Callable[[str], None] | None = None,
                 on_tree: Callable[[str], None] | None = None, height: int = 400):
        lay = network_schematic(network.names, network.is_vein, network.parent,
                                network.daughters, network.paired_vein)
        self.names = list(network.names)
        self.trees = list(lay["beds"]["tree"])
        self._on_vessel, self._on_tree = on_vessel, on_tree
        seg = dict(lay["segments"])
        seg["color"] = [VEIN_COLOR if k == "vein" else ARTERY_COLOR for k in seg["kind"]]
        seg["width"] = [2.0 + 5.0 * float(r) for r in network.radius]
        seg["length"] = [float(v) for v in network.length]
        seg["radius"] = [float(v) for v in network.radius]
        seg["label_y"] = [y + 0.16 for y in seg["ym"]]
        (x0, x1), (y0, y1) = lay["bounds"]
        fig = figure(name="fig-network", height=height, sizing_mode="stretch_width",
                     x_range=Range1d(x0, x1), y_range=Range1d(y0, y1), tools="",
                     toolbar_location=None)
        _style(fig, "", "")
        fig.axis.visible = False
        fig.grid.visible = False
        fig.min_border_left = 8
        fig.min_border_right = 8
        self.segments = ColumnDataSource(seg, name="cds-network-segments")
        self.beds = ColumnDataSource(lay["beds"], name="cds-network-beds")
        con = dict(lay["connectors"])
        con["color"] = [VEIN_COLOR if k == "vein" else ARTERY_COLOR for k in con["kind"]]
        fig.segment("x0", "y0", "x1", "y1", source=ColumnDataSource(con), line_color="color",
                    line_width=2, line_alpha=0.55)
        bed = fig.rect("x", "y", width=0.8, height=0.55, source=self.beds, fill_color=TREE_COLOR,
                       fill_alpha=0.25, line_color=TREE_COLOR, hatch_pattern="x",
                       hatch_color=TREE_COLOR, hatch_alpha=0.45, hatch_scale=8,
                       selection_fill_alpha=0.55, selection_line_color=PICK_COLOR,
                       selection_line_width=2.5, nonselection_fill_alpha=0.25,
                       nonselection_line_alpha=1.0, nonselection_hatch_alpha=0.45)
        visible = fig.segment("x0", "y0", "x1", "y1", source=self.segments, line_color="color",
                              line_width="width", line_cap="round",
                              selection_line_color=PICK_COLOR, nonselection_line_alpha=0.9,
                              nonselection_line_color="color")
        # an invisible, fat copy makes thin vessels easy to hit
        hit = fig.segment("x0", "y0", "x1", "y1", source=self.segments, line_alpha=0.0,
                          line_width=18, selection_line_alpha=0.0, nonselection_line_alpha=0.0)
        # labels share the segments' source: keep them opaque whatever is selected
        fig.text("xm", "label_y", text="name", source=self.segments, text_font_size="9.5px",
                 text_align="center", text_baseline="bottom", text_color="#34495e",
                 text_font={"value": _FONT}, nonselection_text_alpha=1.0,
                 selection_text_color="#1f2d3d", selection_text_font_style="bold")
        fig.text([lay["inlet"][0]], [lay["inlet"][1]], text=["RV"], text_align="right",
                 text_baseline="middle", text_font_size="11px", text_font_style="bold",
                 text_color=ARTERY_COLOR)
        fig.text([lay["outlet"][0]], [lay["outlet"][1]], text=["LA"], text_align="left",
                 text_baseline="middle", text_font_size="11px", text_font_style="bold",
                 text_color=VEIN_COLOR)
        fig.text([lay["x_bed"]], [y1 - 0.1], text=["structured trees"], text_align="center",
                 text_baseline="top", text_font_size="10px", text_color=TREE_COLOR)
        fig.add_tools(TapTool(renderers=[hit, bed]))
        fig.add_tools(HoverTool(renderers=[hit], tooltips=[
            ("vessel", "@name (@kind)"), ("length", "@length{0.00} cm"),
            ("radius", "@radius{0.000} cm")]))
        fig.add_tools(HoverTool(renderers=[bed], tooltips=[("structured tree", "@tree -> @vein")]))
        del visible
        self.segments.selected.on_change("indices", self._vessel_tapped)
        self.beds.selected.on_change("indices", self._tree_tapped)
        self.figure = fig
        self._vessel: str | None = None
        self._tree: str | None = None

    # Bokeh callbacks: a tap on empty space clears the selection; restore the pick instead.
    def _vessel_tapped(self, attr, old, new) -> None:
        if new:
            name = self.names[new[0]]
            if name != self._vessel and self._on_vessel is not None:
                self._on_vessel(name)
        elif self._vessel is not None:
            self.segments.selected.indices = [self.names.index(self._vessel)]

    def _tree_tapped(self, attr, old, new) -> None:
        if new:
            name = self.trees[new[0]]
            if name != self._tree and self._on_tree is not None:
                self._on_tree(name)
        elif self._tree is not None:
            self.beds.selected.indices = [self.trees.index(self._tree)]

    def show_vessel(self, name: str) -> None:
        self._vessel = name
        index = [self.names.index(name)]
        if list(self.segments.selected.indices) != index:
            self.segments.selected.indices = index

    def show_tree(self, name: str) -> None:
        self._tree = name
        index = [self.trees.index(name)]
        if list(self.beds.selected.indices) != index:
            self.beds.selected.indices = index


class IntervalFigure:
    """The fit's marginals: per input, its 5-95 % (thin) and 25-75 % (thick) posterior
    interval and its MAP (dot), as fractions of the input's prior range, so that all inputs
    share one axis and an interval that fills the range reads as "not determined".

    Sources ``cds-fit-intervals`` (columns ``name``, ``f05``, ``f25``, ``f50``, ``f75``,
    ``f95``, ``f_map``)."""

    def __init__(self, names: Sequence[str], height: int = 260):
        self.names = list(names)
        fig = figure(name="fig-fit-intervals", height=height, sizing_mode="stretch_width",
                     y_range=FactorRange(*reversed(self.names)), x_range=Range1d(-0.02, 1.02),
                     tools="save", toolbar_location=None, title="")
        _style(fig, "position in the prior range (0 = lower bound, 1 = upper)", "")
        self.source = ColumnDataSource({k: [] for k in ("name", "f05", "f25", "f50", "f75",
                                                        "f95", "f_map")},
                                       name="cds-fit-intervals")
        fig.hbar(y="name", left="f05", right="f95", height=0.12, source=self.source,
                 color="#0072B2", alpha=0.5)
        fig.hbar(y="name", left="f25", right="f75", height=0.4, source=self.source,
                 color="#0072B2", alpha=0.8)
        fig.scatter(x="f_map", y="name", source=self.source, size=8, color="#D55E00",
                    legend_label="MAP")
        fig.legend.location = "top_right"
        fig.legend.label_text_font_size = "8pt"
        self.figure = fig

    def set(self, rows: Sequence[Mapping]) -> None:
        def num(v):
            return float("nan") if v is None else float(v)

        names = [r["name"] for r in rows]
        if names != self.names:  # another surrogate's inputs (8 or 10)
            self.names = names
            self.figure.y_range.factors = list(reversed(names))
        self.source.data = {
            "name": names,
            **{k: [num(r[k]) for r in rows] for k in ("f05", "f25", "f50", "f75", "f95",
                                                      "f_map")}}


class PredictiveFigure:
    """The data with the surrogate at the MAP and the posterior-predictive 5-95 % band.

    Sources ``cds-fit-data``, ``cds-fit-map`` and ``cds-fit-band``."""

    def __init__(self, height: int = 260):
        fig = figure(name="fig-fit-predictive", height=height, sizing_mode="stretch_width",
                     tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll=None, title="")
        _style(fig, "time in cycle [s]", "")
        self.band = ColumnDataSource({"x": [], "lo": [], "hi": []}, name="cds-fit-band")
        self.map = ColumnDataSource({"x": [], "y": []}, name="cds-fit-map")
        self.data = ColumnDataSource({"x": [], "y": []}, name="cds-fit-data")
        fig.varea(x="x", y1="lo", y2="hi", source=self.band, fill_color="#0072B2",
                  fill_alpha=0.25, legend_label="posterior predictive 5-95 %")
        self._line = fig.line(x="x", y="y", source=self.map, color="#0072B2", line_width=2,
                              legend_label="surrogate at the MAP")
        self._marks = fig.scatter(x="x", y="y", source=self.map, color="#0072B2", size=9,
                                  marker="diamond", visible=False)
        fig.scatter(x="x", y="y", source=self.data, color="black", size=4,
                    legend_label="data")
        fig.legend.location = "top_right"
        fig.legend.label_text_font_size = "8pt"
        self.figure = fig

    def set(self, columns: Mapping[str, Sequence[float]], *, waveform: bool, y_label: str,
            stats: Sequence[str] = ()) -> None:
        x = list(columns["x"])
        self.figure.yaxis.axis_label = y_label
        self.figure.xaxis.axis_label = "time in cycle [s]" if waveform else ""
        names = {"max": "systolic", "min": "diastolic", "mean": "mean"}
        self.figure.xaxis.ticker = BasicTicker() if waveform else FixedTicker(ticks=x)
        self.figure.xaxis.major_label_overrides = ({} if waveform else
                                                   {i: names.get(s, s)
                                                    for i, s in zip(x, stats, strict=False)})
        self._line.visible = waveform
        self._marks.visible = not waveform
        self.data.data = {"x": x, "y": list(columns["data"])}
        self.map.data = {"x": x, "y": list(columns["map"])}
        if "q05" in columns:
            self.band.data = {"x": x, "lo": list(columns["q05"]), "hi": list(columns["q95"])}
        else:
            self.band.data = {"x": [], "lo": [], "hi": []}
