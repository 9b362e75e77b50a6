"""Figures 2-10 of Colebank & Chesler from a surrogate: HoloViews objects, PNG and HTML.

Every figure of the paper's Results section has a builder that takes a
:class:`~model.uq.surrogate.Surrogate` (or, for Figs. 2 and 10, the numbers it needs) and
returns a HoloViews :class:`~holoviews.Layout` carrying options for both the matplotlib
backend (publication PNG) and the bokeh backend (interactive HTML). :func:`render_figures`
writes all of them. This module renders; the numbers behind the figures are computed in
:mod:`model.uq.analysis` and the paper's quoted values set beside ours in
:mod:`model.uq.paper` (:func:`comparison_rows`); both are re-exported here.

==========  ============================================================================
figure      content (builder)
==========  ============================================================================
Fig. 2      validation MSE vs training size per degree, MPA and large veins (:func:`fig2`)
Fig. 3      mean and prior band of pressure, flow, WSS over the cycle: MPA, LPA, RPA (:func:`fig3`)
Fig. 4      the same in the four large veins LIV, LSV, RIV, RSV (:func:`fig4`)
Fig. 5      mean and prior band of FCW, FDW, BCW, BDW: arteries, veins, zoom (:func:`fig5`)
Fig. 6      generalized Sobol' indices of pressure, flow, WSS, CS: arteries, veins (:func:`fig6`)
Fig. 7      generalized Sobol' indices of the four wave types: arteries, veins (:func:`fig7`)
Fig. 8      distal profiles (mean and prior band) along the alpha and beta pathways (:func:`fig8`)
Fig. 9      distal generalized Sobol' indices, median and range over the trees (:func:`fig9`)
Fig. 10     one realisation with the S1/S2 systolic venous flow peaks (:func:`fig10`)
==========  ============================================================================

Conventions
-----------
* Bands (Figs. 3, 4, 5, 8): ``band='quantile'`` (default) shades the 5-95 % prior quantiles,
  from the surrogate sampled at 1024 scrambled-Sobol' points of the prior
  (:func:`model.uq.analysis.prior_quantiles`): they follow the skewed distributions and never
  leave the range of the output (no negative pressure, WSS or CS, no wave intensity of the
  wrong sign). ``band='sd'`` shades the paper's mean +/- 1 sd. The title says which.
* Proximal quantities are taken at one location of every vessel, ``location='mid'`` by
  default (the records keep proximal, mid and distal; the paper does not say which it shows).
* Sobol' bars (Figs. 6, 7, 9) show the **median** over the vessels (or trees) as the bar and
  the **range** (min-max) as whiskers, first-order ``S_i`` as the light bar and total
  ``S_Ti`` as the dark bar of each parameter's colour. Time series use the generalized
  indices at the end of the cycle (paper eq. 30, :meth:`Surrogate.generalized`), the scalar
  proximal CS ordinary indices, the distal profiles the generalized indices along the
  50-point ``point`` axis (variance-weighted over the pathway, eq. 30 with the normalised
  position in place of time).
* The paper's FEW/BEW (expansion waves) are this project's FDW/BDW (decompression waves).
* Wave intensities are plotted in kW/m^2 (records hold W/m^2).
* Fig. 8's x axis is the distance along the pathway (``x='distance'``, default): artery root
  (0) -> capillaries -> vein root, in cm of the nominal tree (the records' 50 points are
  fractions of the pathway's generations, whose number varies with the sample; they are
  placed at the nominal tree's distances, :func:`model.uq.analysis.pathway_distance`).
  ``x='normalised'`` keeps the records' axis: root (0) -> capillaries (1) -> vein root (2).
  Flow is on a log axis by default. The venous records already run from the smallest vein
  (point 0) to the vein root (point 49), so no reversal is needed.
* Fig. 9's CS panels use the generalized indices along the pathway by default;
  ``cs='pointwise'`` uses the paper's convention (numerics §10, Q22b): ordinary indices at the last
  profile point (arterial: the capillary end; venous: the vein root).

HoloViews (with both plotting backends) is imported by this module, so ``import model``
never loads it: import :mod:`model.uq.figures` explicitly.

References
----------
M. J. Colebank, N. C. Chesler, "Efficient uncertainty quantification in a multiscale model
of pulmonary arterial and venous hemodynamics", Biomech. Model. Mechanobiol. (2024).
doi:10.1007/s10237-024-01875-x
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import holoviews as hv
import holoviews.plotting.bokeh  # noqa: F401  (registers the bokeh backend's options)
import holoviews.plotting.mpl  # noqa: F401  (registers the matplotlib backend's options)
import numpy as np
from numpy.typing import NDArray

from ..labels import (
    DEFAULT_TREE,
    LOCATIONS,
    PARAMETER_LABELS,
    QUANTITIES,
    WAVE_COLOURS,
    WAVE_NAMES,
    display_unit,
)
from .analysis import (  # noqa: F401  (re-exported: the numbers behind the figures)
    DISTAL_GROUPS,
    PROXIMAL_GROUPS,
    WAVE_GROUPS,
    IndexSummary,
    _coords,
    _ejection_end,
    _network,
    _vessel_sets,
    distal_index_summary,
    proximal_index_summary,
    select_realisation,
    validation_errors,
    venous_flow_peaks,
)
from .paper import comparison_rows  # noqa: F401  (re-exported)

__all__ = [
    "ARTERY_COLOUR",
    "DISTAL_GROUPS",
    "IndexSummary",
    "PARAMETER_COLOURS",
    "PARAMETER_LABELS",
    "PARAMETER_TEX",
    "PROXIMAL_GROUPS",
    "VEIN_COLOUR",
    "WAVE_COLOURS",
    "WAVE_GROUPS",
    "build_figures",
    "comparison_rows",
    "distal_index_summary",
    "fig2",
    "fig3",
    "fig4",
    "fig5",
    "fig6",
    "fig7",
    "fig8",
    "fig9",
    "fig10",
    "proximal_index_summary",
    "render_figures",
    "select_realisation",
    "sobol_bars",
    "uncertainty_bands",
    "validation_errors",
    "venous_flow_peaks",
]

# --------------------------------------------------------------------------- vocabulary

#: Parameter labels for HTML are model.labels.PARAMETER_LABELS (unicode; bokeh canvas text
#: has no TeX without MathJax).
#: Parameter labels for PNG (matplotlib mathtext, the paper's notation).
PARAMETER_TEX: dict[str, str] = {
    "K_A": r"$K_A$", "K_ST": r"$K_{ST}$", "K_V": r"$K_V$", "alpha": r"$\alpha$",
    "beta": r"$\beta$", "lrr_A": r"$\ell_{rr}^A$", "lrr_V": r"$\ell_{rr}^V$",
    "r_min": r"$r_{min}$",
}

#: One colour per parameter in every figure (Paul Tol's colour-blind safe "muted" scheme).
PARAMETER_COLOURS: dict[str, str] = {
    "K_A": "#332288", "K_ST": "#88CCEE", "K_V": "#44AA99", "alpha": "#117733",
    "beta": "#999933", "lrr_A": "#DDCC77", "lrr_V": "#CC6677", "r_min": "#882255",
}

#: Band colours of Figs. 3/8 (arteries, blue) and 4/8 (veins, red), as in the paper.
ARTERY_COLOUR = "#2166AC"
VEIN_COLOUR = "#B2182B"

#: Quantity -> (axis label, unit as displayed); units from model.labels.QUANTITIES.
_QUANTITY = {q: (axis, display_unit(QUANTITIES[q][1]))
             for q, axis in (("pressure", "Pressure"), ("flow", "Flow"), ("wss", "WSS"),
                             ("cs", "CS"))}

_WAVE_NAMES = WAVE_NAMES

#: Records hold W/m^2; plots show kW/m^2 so that the ticks stay readable.
_W_PER_KW = 1e3


#: Panel sizes: bokeh pixels, matplotlib inches per panel and resolution.
_BK_W, _BK_H = 300, 230
_MPL_IN = 2.6
_DPI = 150


# --------------------------------------------------------------------------- small helpers


def _label(quantity: str, unit: str | None = None) -> str:
    name, default_unit = _QUANTITY.get(quantity, (quantity, ""))
    unit = default_unit if unit is None else unit
    return f"{name} [{unit}]" if unit else name


def _dim(name: str, label: str) -> hv.Dimension:
    return hv.Dimension(name, label=label)


_TIME = _dim("t", "Time [s]")


class _Styles:
    """Element styles of one panel, keyed by generated group names.

    Setting options element by element costs two ``.opts`` calls each (one per backend),
    which dominates building a figure; instead every element gets a group naming its style
    (``hv.Curve(..., group=styles("Curve", ...))``) and :func:`_panel` applies all of them,
    with the panel's own options, in one call per backend.
    """

    def __init__(self) -> None:
        self.mpl: dict[str, dict[str, Any]] = {}
        self.bk: dict[str, dict[str, Any]] = {}
        self._keys: dict[tuple, str] = {}

    def __call__(self, kind: str, *, both: dict | None = None, mpl: dict | None = None,
                 bk: dict | None = None) -> str:
        m = {**(both or {}), **(mpl or {})}
        b = {**(both or {}), **(bk or {})}
        ident = (kind, repr(sorted(m.items())), repr(sorted(b.items())))
        if ident not in self._keys:
            group = f"Style{len(self._keys)}"
            self._keys[ident] = group
            self.mpl[f"{kind}.{group}"] = m
            self.bk[f"{kind}.{group}"] = b
        return self._keys[ident]


def _panel(obj, title: str = "", *, styles: _Styles | None = None,
           xlabel: str | None = None, ylabel: str | None = None,
           legend: bool = False, logy: bool = False, ylim: tuple | None = None,
           xlim: tuple | None = None, xticks: Any = None, xticks_tex: Any = None,
           aspect: float = 1.45, width: int = _BK_W, height: int = _BK_H):
    """Panel-level options (title, axes, size) and the element styles, both backends."""
    both: dict[str, Any] = {"title": title, "show_legend": legend, "logy": logy}
    if xlabel is not None:
        both["xlabel"] = xlabel
    if ylabel is not None:
        both["ylabel"] = ylabel
    if ylim is not None:
        both["ylim"] = ylim
    if xlim is not None:
        both["xlim"] = xlim
    mpl: dict[str, Any] = {"aspect": aspect, "fontsize": {"title": 9, "labels": 8,
                                                          "ticks": 7, "legend": 7}}
    bk: dict[str, Any] = {"width": width, "height": height, "tools": ["hover"],
                          "fontsize": {"title": "10pt", "labels": "9pt", "ticks": "8pt"}}
    if xticks is not None:
        bk["xticks"] = xticks
        mpl["xticks"] = xticks_tex if xticks_tex is not None else xticks
    if logy:
        mpl["hooks"] = [_box_aspect(aspect)]
    if legend:
        mpl["legend_position"] = "best"
        bk["legend_position"] = "top_right"
    kind = type(obj).__name__
    mpl_specs = {**(styles.mpl if styles else {}), kind: {**both, **mpl}}
    bk_specs = {**(styles.bk if styles else {}), kind: {**both, **bk}}
    obj.opts(mpl_specs, backend="matplotlib")
    obj.opts(bk_specs, backend="bokeh")
    return obj


def _box_aspect(aspect: float):
    """matplotlib hook: HoloViews applies a numeric ``aspect`` to log axes in data units,
    which squashes them; fix the box aspect instead."""

    def hook(plot, element):
        ax = plot.handles["axis"]
        ax.set_aspect("auto")
        ax.set_box_aspect(1.0 / aspect)

    return hook


def _layout(panels: Sequence, cols: int, title: str, title_tex: str | None = None,
            vspace: float = 0.15, hspace: float = 0.4):
    """A titled layout without automatic sublabels (titles carry the paper's (a), (b)...);
    ``title_tex`` is the PNG's title where it differs (matplotlib mathtext); ``vspace`` and
    ``hspace`` the PNG's gaps between panels (fractions of a panel)."""
    lay = hv.Layout(list(panels)).cols(cols)
    lay.opts(title=title if title_tex is None else title_tex, sublabel_format="",
             fig_inches=_MPL_IN, hspace=hspace, vspace=vspace, fontsize={"title": 11},
             backend="matplotlib")
    lay.opts(title=title, shared_axes=True, backend="bokeh")
    return lay


def _select(surrogate, group: str, **sel: Any) -> tuple[NDArray, NDArray]:
    """Mean and sd of a group at coordinate labels (e.g. vessel='MPA', location='mid')."""
    spec = surrogate.layout[group]
    take: list[Any] = []
    for dim in spec["dims"]:
        if dim in sel:
            take.append(list(spec["coords"][dim]).index(sel[dim]))
        else:
            take.append(slice(None))
    return (np.asarray(surrogate.mean[group])[tuple(take)],
            np.asarray(surrogate.sd[group])[tuple(take)])


#: Band kinds and the words the titles use for them.
BANDS = {"quantile": "mean and 5–95 % prior quantiles", "sd": "mean ± 1 sd"}

def _quantiles(surrogate, group: str, cache: dict) -> tuple[NDArray, NDArray]:
    """5-95 % prior quantiles of a whole group; ``cache`` (one per figure) keeps them for
    the figure's other panels."""
    from .analysis import prior_quantiles

    if group not in cache:
        cache[group] = prior_quantiles(surrogate, group, n=1024)
    return cache[group]


def _check_band(band: str) -> None:
    if band not in BANDS:
        raise ValueError(f"band {band!r} must be one of {', '.join(BANDS)}")


def _bands(surrogate, group: str, band: str, cache: dict,
           **sel: Any) -> tuple[NDArray, NDArray, NDArray]:
    """Mean and the band's lower and upper edges of a group at coordinate labels."""
    _check_band(band)
    mean, sd = _select(surrogate, group, **sel)
    if band == "sd":
        return mean, mean - sd, mean + sd
    lo, hi = _quantiles(surrogate, group, cache)
    spec = surrogate.layout[group]
    take = tuple(list(spec["coords"][d]).index(sel[d]) if d in sel else slice(None)
                 for d in spec["dims"])
    return mean, lo[take], hi[take]


def _band(st: _Styles, x: NDArray, mean: NDArray, lo: NDArray, hi: NDArray, xdim, ydim,
          colour: str, label: str = "", floor: float | None = None):
    """Mean curve (black unless ``label``) over a band shaded from ``lo`` to ``hi``."""
    mean = np.asarray(mean, dtype=float)
    lower = mean - np.asarray(lo, dtype=float)
    sd = np.asarray(hi, dtype=float) - mean
    if floor is not None:
        # log axes: keep the lower edge positive (documented where used)
        lower = np.minimum(lower, mean - floor * np.abs(mean))
        lower = np.maximum(lower, 0.0)
    # 'color' too: otherwise the overlay's colour cycle overrides the face colour
    band = st("Spread", mpl={"color": colour, "facecolor": colour, "alpha": 0.3,
                             "linewidth": 0},
              bk={"color": colour, "fill_color": colour, "fill_alpha": 0.3, "line_alpha": 0})
    spread = hv.Spread((x, mean, lower, sd), kdims=[xdim], vdims=[ydim, "lower", "upper"],
                       label=label, group=band)
    line = "black" if not label else colour
    mean_style = st("Curve", mpl={"color": line, "linewidth": 1.3},
                    bk={"color": line, "line_width": 2})
    curve = hv.Curve((x, mean), kdims=[xdim], vdims=[ydim], label=label, group=mean_style)
    return spread * curve


# --------------------------------------------------------------------------- Fig. 2


_DEGREE_COLOURS = {2: "#E69F00", 3: "#56B4E9", 4: "#009E73", 5: "#CC79A7", 6: "#0072B2"}
# markers only in the PNG: bokeh lines have none (and Scatter layers double the render time)
_VESSEL_MARKERS = {"MPA": "o", "LIV": "s", "LSV": "^", "RIV": "v", "RSV": "D"}
_VESSEL_DASH = {"MPA": ("-", "solid"), "LIV": ("--", "dashed"), "LSV": (":", "dotted"),
                "RIV": ("-.", "dashdot"), "RSV": ((0, (5, 1, 1, 1, 1, 1)), "dotdash")}
_MSE_UNITS = {q: (u + "²" if "/" not in u else f"({u})²") for q, (_, u) in _QUANTITY.items()}


def fig2(errors: Mapping, quantities: Sequence[str] = PROXIMAL_GROUPS,
         vessels: Sequence[str] | None = None) -> hv.Layout:
    """Fig. 2: validation MSE of the PCE against training-set size, per degree.

    Parameters
    ----------
    errors : mapping
        ``errors[degree][n_train][quantity][vessel]`` = mean validation MSE over the held-out
        runs (paper eq. 35, averaged over the output vector) [unit^2 of the quantity].
    quantities : sequence of str
        One panel each, (a)-(d): pressure, flow, WSS, CS.
    vessels : sequence of str, optional
        Curves per degree (default: every vessel in the data, the paper's MPA and four
        large veins).

    Returns
    -------
    holoviews.Layout
        Log y axis; colour = degree K, line style (and, in the PNG, marker) = vessel.
    """
    degrees = sorted(int(k) for k in errors)
    if not degrees:
        raise ValueError("errors is empty")
    if vessels is None:
        seen: list[str] = []
        for d in degrees:
            for n in errors[d]:
                for q in errors[d][n]:
                    seen += [v for v in errors[d][n][q] if v not in seen]
        vessels = seen
    panels = []
    xdim = _dim("n_train", "Training runs [–]")
    nowhere = [(np.nan, np.nan), (np.nan, np.nan)]
    for k, quantity in enumerate(quantities):
        ydim = _dim(f"mse_{quantity}", f"MSE [{_MSE_UNITS.get(quantity, '')}]")
        overlay = []
        st = _Styles()
        for d in degrees:
            sizes = sorted(int(n) for n in errors[d] if quantity in errors[d][n])
            colour = _DEGREE_COLOURS.get(d, "#555555")
            for v in vessels:
                pts = [(n, float(errors[d][n][quantity][v])) for n in sizes
                       if v in errors[d][n][quantity]]
                if not pts:
                    continue
                m_mpl = _VESSEL_MARKERS.get(v, "o")
                dash_mpl, dash_bk = _VESSEL_DASH.get(v, ("-", "solid"))
                c = hv.Curve(pts, kdims=[xdim], vdims=[ydim], group=st(
                    "Curve", mpl={"color": colour, "linewidth": 1.1, "linestyle": dash_mpl,
                                  "marker": m_mpl, "ms": 3.5},
                    bk={"color": colour, "line_width": 1.8, "line_dash": dash_bk}))
                overlay.append(c)
        legend = k == 1
        if legend:
            # a factored legend (colour = degree, style = vessel) from invisible NaN glyphs
            for d in degrees:
                lc = hv.Curve(nowhere, kdims=[xdim], vdims=[ydim], label=f"K = {d}", group=st(
                    "Curve", both={"color": _DEGREE_COLOURS.get(d, "#555555")},
                    mpl={"linewidth": 1.5}, bk={"line_width": 2}))
                overlay.append(lc)
            for v in vessels:
                m_mpl = _VESSEL_MARKERS.get(v, "o")
                dash_mpl, dash_bk = _VESSEL_DASH.get(v, ("-", "solid"))
                lc = hv.Curve(nowhere, kdims=[xdim], vdims=[ydim], label=v, group=st(
                    "Curve", both={"color": "#555555"},
                    mpl={"linestyle": dash_mpl, "marker": m_mpl, "ms": 4, "linewidth": 1},
                    bk={"line_dash": dash_bk, "line_width": 1.5}))
                overlay.append(lc)
        title = f"({chr(97 + k)}) {_QUANTITY.get(quantity, (quantity,))[0]}"
        ov = hv.Overlay(overlay)
        _panel(ov, title, styles=st, logy=True, legend=legend, aspect=1.25,
               xlabel=None if k >= 2 else "")
        if legend:
            # many glyphs: above the default legend_limit, which would drop the legend
            ov.opts(legend_position="right", legend_limit=1000, backend="matplotlib")
            # bokeh: inside, bottom left (errors fall with n), so the panels keep one width
            ov.opts(legend_position="bottom_left", legend_limit=1000,
                    legend_opts={"label_text_font_size": "7.5pt", "spacing": 0,
                                 "padding": 3, "glyph_height": 12, "label_height": 12,
                                 "background_fill_alpha": 0.8},
                    backend="bokeh")
        panels.append(ov)
    # vspace: the lower row's titles clear the upper row's tick labels
    return _layout(panels, 2, "Fig. 2  PCE validation error (100 held-out runs) vs "
                              "training size and degree K", vspace=0.32)


# --------------------------------------------------------------------------- Figs. 3, 4


def uncertainty_bands(surrogate, vessels: Sequence[str], colour: str, *,
                      quantities: Sequence[str] = ("pressure", "flow", "wss"),
                      location: str = "mid", title: str = "",
                      band: str = "quantile") -> hv.Layout:
    """Mean (black) and a shaded prior band over the cycle, vessels by quantities.

    Parameters
    ----------
    surrogate : Surrogate
    vessels : sequence of str
        One column each, labelled (a), (b), ...
    colour : str
        Band colour.
    quantities : sequence of str
        One row each (time-series groups).
    location : str
        'proximal', 'mid' or 'distal'.
    title : str
        Figure title.
    band : {'quantile', 'sd'}
        5-95 % prior quantiles (default) or mean +/- 1 sd (the paper's).

    Returns
    -------
    holoviews.Layout
    """
    t = np.asarray(_coords(surrogate, quantities[0], "time"), dtype=float)
    panels = []
    cache: dict = {}
    for r, q in enumerate(quantities):
        ydim = _dim(q, _label(q))
        for c, v in enumerate(vessels):
            mean, lo, hi = _bands(surrogate, q, band, cache, vessel=v, location=location)
            st = _Styles()
            ov = _band(st, t, mean, lo, hi, _TIME, ydim, colour)
            _panel(ov, f"({chr(97 + c)}) {v}" if r == 0 else "", styles=st,
                   xlabel=None if r == len(quantities) - 1 else "")
            panels.append(ov)
    return _layout(panels, len(vessels), title)


def fig3(surrogate, vessels: Sequence[str] = ("MPA", "LPA", "RPA"),
         location: str = "mid", band: str = "quantile") -> hv.Layout:
    """Fig. 3: pressure, flow and WSS (rows) in the MPA, LPA and RPA (columns), mean
    (black) and prior band (blue).

    Parameters
    ----------
    surrogate : Surrogate
    vessels : sequence of str
    location : str
        'proximal', 'mid' or 'distal' along each vessel.
    band : {'quantile', 'sd'}
        5-95 % prior quantiles (default) or the paper's mean +/- 1 sd.
    """
    _check_band(band)
    return uncertainty_bands(surrogate, vessels, ARTERY_COLOUR, location=location, band=band,
                             title=f"Fig. 3  Proximal arteries ({location}): {BANDS[band]}")


def fig4(surrogate, vessels: Sequence[str] | None = None, location: str = "mid",
         network=None, band: str = "quantile") -> hv.Layout:
    """Fig. 4: pressure, flow and WSS in the four large veins, mean (black) and prior band
    (red).

    Parameters
    ----------
    surrogate : Surrogate
    vessels : sequence of str, optional
        Default: the left-atrial outlets of the network (LIV, LSV, RIV, RSV).
    location : str
    network : Network, optional
    band : {'quantile', 'sd'}
        5-95 % prior quantiles (default) or the paper's mean +/- 1 sd.
    """
    _check_band(band)
    if vessels is None:
        vessels = _vessel_sets(_network(network))["large_veins"]
    return uncertainty_bands(surrogate, vessels, VEIN_COLOUR, location=location, band=band,
                             title=f"Fig. 4  Proximal veins ({location}): {BANDS[band]}")


# --------------------------------------------------------------------------- Fig. 5


def _wave_panel(surrogate, vessel: str, location: str, ydim, title: str, legend: bool,
                ylim: tuple | None, xlabel: str | None = None, band: str = "quantile",
                cache: dict | None = None):
    t = np.asarray(_coords(surrogate, "fcw", "interval"), dtype=float)
    dt = float(np.diff(t).mean()) if t.size > 1 else 0.0
    t = t + 0.5 * dt  # an interval's intensity belongs to its midpoint
    layers = []
    st = _Styles()
    for w in WAVE_GROUPS:
        mean, lo, hi = _bands(surrogate, w, band, {} if cache is None else cache,
                              vessel=vessel, location=location)
        layers.append(_band(st, t, mean / _W_PER_KW, lo / _W_PER_KW, hi / _W_PER_KW, _TIME,
                            ydim, WAVE_COLOURS[w], label=_WAVE_NAMES[w]))
    ov = hv.Overlay(layers)
    _panel(ov, title, styles=st, legend=legend, ylim=ylim, xlabel=xlabel)
    return ov


def _wave_limits(surrogate, vessels: Sequence[str], location: str,
                 band: str = "quantile", cache: dict | None = None) -> tuple[float, float]:
    cache = {} if cache is None else cache
    lo, hi = 0.0, 0.0
    for v in vessels:
        for w in WAVE_GROUPS:
            _, a, b = _bands(surrogate, w, band, cache, vessel=v, location=location)
            lo = min(lo, float(np.min(a)))
            hi = max(hi, float(np.max(b)))
    pad = 0.05 * (hi - lo)
    return (lo - pad) / _W_PER_KW, (hi + pad) / _W_PER_KW


def fig5(surrogate, arteries: Sequence[str] = ("MPA", "LPA", "RPA"),
         veins: Sequence[str] | None = None, zoom: Sequence[str] | None = ("LSV", "RIV", "RSV"),
         location: str = "mid", network=None, band: str = "quantile") -> hv.Layout:
    """Fig. 5: wave intensities (mean and prior band) of FCW, FDW, BCW and BDW.

    Row (a) the first three arteries, (b) the four large veins on one scale, (c) a zoom on
    ``zoom`` (the paper: LSV, RIV, RSV, whose waves are small next to the LIV's).

    Parameters
    ----------
    surrogate : Surrogate
    arteries, veins, zoom : sequence of str
        ``veins`` defaults to the network's large veins; ``zoom=None`` leaves row (c) out.
    location : str
    network : Network, optional
    band : {'quantile', 'sd'}
        5-95 % prior quantiles (default; a wave keeps its sign) or the paper's mean +/- 1 sd.

    Returns
    -------
    holoviews.Layout
        Intensities in kW/m^2 at interval midpoints; the paper's FEW/BEW are FDW/BDW.
    """
    _check_band(band)
    if veins is None:
        veins = _vessel_sets(_network(network))["large_veins"]
    label = "Wave intensity [kW/m²]"
    cols = max(len(arteries), len(veins), len(zoom or ()))
    panels: list = []
    rows = [("a", arteries, _dim("wi_art", label)), ("b", veins, _dim("wi_ven", label))]
    if zoom:
        rows.append(("c", zoom, _dim("wi_zoom", label)))
    cache: dict = {}
    for letter, vessels, ydim in rows:
        ylim = _wave_limits(surrogate, vessels, location, band, cache)
        row = [_wave_panel(surrogate, v, location, ydim,
                           f"({letter}) {v}" + (" (zoom)" if letter == "c" else ""),
                           legend=(letter == "a" and i == 0), ylim=ylim,
                           xlabel=None if letter == rows[-1][0] else "", band=band,
                           cache=cache)
               for i, v in enumerate(vessels)]
        if letter == "c":
            # put each zoom under its vessel in row (b)
            slots: list = [hv.Empty() for _ in range(cols)]
            for v, p in zip(vessels, row):
                slots[list(veins).index(v) if v in veins else row.index(p)] = p
            row = slots
        panels += row + [hv.Empty() for _ in range(cols - len(row))]
    return _layout(panels, cols, f"Fig. 5  Wave intensity ({location}): {BANDS[band]}")


# --------------------------------------------------------------------------- Figs. 6, 7, 9


#: Key to the bar shades, appended to the titles of Figs. 6, 7, 9.
_BAR_KEY = "\nlight bars: first order Sᵢ, dark bars: total order S_Tᵢ"
#: (doubled braces: HoloViews formats titles with str.format)
_BAR_KEY_TEX = "\nlight bars: first order $S_i$, dark bars: total order $S_{{T_i}}$"


def _tint(colour: str, amount: float = 0.55) -> str:
    """Mix a hex colour with white (the light first-order bars)."""
    rgb = [int(colour[i:i + 2], 16) for i in (1, 3, 5)]
    mixed = [round(c + (255 - c) * amount) for c in rgb]
    return "#" + "".join(f"{c:02x}" for c in mixed)


def sobol_bars(summary: IndexSummary, title: str = "", *, ylabel: str = "Sobol' index [–]"):
    """Bars of median first-order (light) and total (dark) indices, whiskers min-max.

    Parameters
    ----------
    summary : IndexSummary
    title : str
    ylabel : str

    Returns
    -------
    holoviews.Overlay
    """
    names = summary.names
    half, gap = 0.36, 0.03
    rects, whiskers = [], []
    for i, n in enumerate(names):
        col = PARAMETER_COLOURS.get(n, "#777777")
        f, tot = summary.first_median[i], summary.total_median[i]
        rects.append((i - half, 0.0, i - gap, f, _tint(col), "first", n))
        rects.append((i + gap, 0.0, i + half, tot, col, "total", n))
        xf, xt = i - (half + gap) / 2, i + (half + gap) / 2
        whiskers.append((xf, f, f - summary.first_min[i], summary.first_max[i] - f))
        whiskers.append((xt, tot, tot - summary.total_min[i], summary.total_max[i] - tot))
    xdim = _dim("param", "Parameter")
    ydim = _dim("index", ylabel)
    st = _Styles()
    r = hv.Rectangles(rects, kdims=[xdim, ydim, "x1", "y1"],
                      vdims=["colour", "order", "parameter"], group=st(
                          "Rectangles",
                          mpl={"facecolor": "colour", "edgecolor": "#333333", "linewidth": 0.4},
                          bk={"fill_color": "colour", "line_color": "#333333",
                              "line_width": 0.5}))
    e = hv.ErrorBars(whiskers, kdims=[xdim], vdims=[ydim, "neg", "pos"], group=st(
        "ErrorBars", mpl={"color": "black", "linewidth": 0.8, "capsize": 1.5},
        bk={"line_color": "black", "line_width": 1}))
    ov = hv.Overlay([r, e])
    ticks = list(enumerate(PARAMETER_LABELS.get(n, n) for n in names))
    ticks_tex = list(enumerate(PARAMETER_TEX.get(n, n) for n in names))
    _panel(ov, title, styles=st, xlabel="", ylim=(0.0, 1.05), xticks=ticks,
           xticks_tex=ticks_tex, xlim=(-0.6, len(names) - 0.4))
    return ov


def _proximal_bars(surrogate, groups: Sequence[str], names: Mapping[str, str],
                   location: str, network, title: str) -> hv.Layout:
    """Rows (a) arteries and (b) veins of Sobol' bars; ``title`` gets the bar key."""
    sets = _vessel_sets(_network(network))
    panels = []
    for letter, kind in (("a", "arteries"), ("b", "veins")):
        for g in groups:
            s = proximal_index_summary(surrogate, g, sets[kind], location)
            panels.append(sobol_bars(s, f"({letter}) {names[g]}, {kind}"))
    return _layout(panels, len(groups), title + _BAR_KEY, title + _BAR_KEY_TEX)


def fig6(surrogate, location: str = "mid", network=None) -> hv.Layout:
    """Fig. 6: Sobol' indices of pressure, flow, WSS (generalized) and CS (ordinary), median
    and range over (a) the 15 proximal arteries and (b) the 12 proximal veins.

    Parameters
    ----------
    surrogate : Surrogate
    location : str
    network : Network, optional
    """
    names = {g: _QUANTITY[g][0] for g in PROXIMAL_GROUPS}
    return _proximal_bars(surrogate, PROXIMAL_GROUPS, names, location, network,
                          f"Fig. 6  Sobol' indices, proximal vessels ({location}): median (bars) "
                          "and range (whiskers) over the vessels")


def fig7(surrogate, location: str = "mid", network=None) -> hv.Layout:
    """Fig. 7: generalized Sobol' indices of FCW, FDW, BCW and BDW, median and range over
    (a) the proximal arteries and (b) the proximal veins.

    Parameters
    ----------
    surrogate : Surrogate
    location : str
    network : Network, optional
    """
    return _proximal_bars(surrogate, WAVE_GROUPS, _WAVE_NAMES, location, network,
                          f"Fig. 7  Generalized Sobol' indices, wave intensities ({location}): "
                          "median (bars) and range (whiskers) over the vessels")


def fig9(surrogate, cs: str = "generalized") -> hv.Layout:
    """Fig. 9: generalized Sobol' indices of the distal pressure, flow, WSS and CS along the
    pathway (``point`` axis), median and range over the eight trees: (a) alpha arteries,
    (b) beta arteries, (c) alpha veins, (d) beta veins.

    Parameters
    ----------
    surrogate : Surrogate
    cs : {'generalized', 'pointwise'}
        CS panels: generalized indices along the pathway (default), or the paper's
        convention (numerics §10, Q22b): ordinary indices at the last profile point (the capillary
        end of the arterial pathways, the vein root of the venous ones).
    """
    from .analysis import pointwise_index_summary

    if cs not in ("generalized", "pointwise"):
        raise ValueError(f"cs {cs!r} must be 'generalized' or 'pointwise'")
    panels = []
    cases = (("a", "arterial", "alpha"), ("b", "arterial", "beta"),
             ("c", "venous", "alpha"), ("d", "venous", "beta"))
    for letter, side, pathway in cases:
        kind = "arteries" if side == "arterial" else "veins"
        for g in DISTAL_GROUPS:
            q = _QUANTITY[g.removeprefix("distal_")][0]
            if g == "distal_cs" and cs == "pointwise":
                s = pointwise_index_summary(surrogate, g, side, pathway)
                where = "capillary end" if side == "arterial" else "vein root"
                q = f"{q} at the {where}"
            else:
                s = distal_index_summary(surrogate, g, side, pathway)
            panels.append(sobol_bars(
                s, f"({letter}) {q}, {'α' if pathway == 'alpha' else 'β'} {kind}"))
    title = ("Fig. 9  Generalized Sobol' indices along the distal pathways: median (bars) "
             "and range (whiskers) over the 8 trees")
    if cs == "pointwise":
        title += "; CS: pointwise at the last profile point (the paper's convention)"
    return _layout(panels, len(DISTAL_GROUPS), title + _BAR_KEY, title + _BAR_KEY_TEX)


# --------------------------------------------------------------------------- Fig. 8


def fig8(surrogate, tree: str = DEFAULT_TREE, *, log_flow: bool = True,
         band: str = "quantile", x: str = "distance", network=None) -> hv.Layout:
    """Fig. 8: distal profiles (mean and prior band) in one structured tree, (a) alpha and
    (b) beta pathway; rows pressure, flow, WSS and CS.

    The x axis runs artery root -> capillaries (dotted line) -> vein root: the arterial
    profile (blue band), then the venous one (red band).

    Parameters
    ----------
    surrogate : Surrogate
    tree : str
        Terminal artery of the tree (the paper's RIA-D1, default).
    log_flow : bool
        Log axis for the flow (default), which falls by about five decades to the
        capillaries; a mean +/- 1 sd band's lower edge is then clipped at 1 % of the mean.
    band : {'quantile', 'sd'}
        5-95 % prior quantiles (default) or the paper's mean +/- 1 sd.
    x : {'distance', 'normalised'}
        Distance along the pathway in cm of the nominal tree (default; the paper's axis,
        :func:`model.uq.analysis.pathway_distance`), or the records' normalised position
        (0 root, 1 capillaries, 2 vein root).
    network : Network, optional
        For the tree's root radius (default: the network of the surrogate's settings).

    Returns
    -------
    holoviews.Layout
    """
    from .analysis import pathway_distance

    _check_band(band)
    if x not in ("distance", "normalised"):
        raise ValueError(f"x {x!r} must be 'distance' or 'normalised'")
    xi = np.asarray(_coords(surrogate, "distal_pressure", "point"), dtype=float)
    if network is None:
        geometry = (surrogate.metadata.get("settings") or {}).get("geometry", "paper")
        from .. import io

        network = io.load_network("paper" if geometry == "paper" else "reference")
    panels = []
    cache: dict = {}
    for r, g in enumerate(DISTAL_GROUPS):
        q = g.removeprefix("distal_")
        ydim = _dim(g, _label(q))
        log = log_flow and q == "flow"
        for c, pathway in enumerate(("alpha", "beta")):
            if x == "distance":
                d_art, d_ven = pathway_distance(tree, pathway, network, n_points=xi.size)
                cap = float(d_art[-1])
                xs = {"arterial": d_art, "venous": cap + d_ven}
                xdim = _dim(f"x_{pathway}", "Distance along pathway [cm]")
                ticks = None
            else:
                cap = 1.0
                xs = {"arterial": xi, "venous": 1.0 + xi}
                xdim = _dim("xi", "Position along pathway [–]")
                ticks = [(0.0, "artery root"), (1.0, "capillaries"), (2.0, "vein root")]
            layers = []
            st = _Styles()
            for side, colour in (("arterial", ARTERY_COLOUR), ("venous", VEIN_COLOUR)):
                mean, lo, hi = _bands(surrogate, g, band, cache, tree=tree, side=side,
                                      pathway=pathway)
                if log:
                    lo = np.maximum(lo, 1e-3 * np.abs(mean))
                layers.append(_band(st, xs[side], mean, lo, hi, xdim, ydim, colour,
                                    floor=0.01 if log and band == "sd" else None))
            vline = hv.VLine(cap, group=st(
                "VLine", mpl={"color": "black", "linestyle": ":", "linewidth": 1},
                bk={"color": "black", "line_dash": "dotted", "line_width": 1.5}))
            ov = hv.Overlay([*layers, vline])
            title = f"({chr(97 + c)}) {'α' if pathway == 'alpha' else 'β'} pathway" if r == 0 \
                else ""
            _panel(ov, title, styles=st, logy=log, xticks=ticks,
                   xlabel=None if r == len(DISTAL_GROUPS) - 1 else "")
            panels.append(ov)
    axis = ("distance along the pathway of the nominal tree" if x == "distance"
            else "normalised position")
    return _layout(panels, 2, f"Fig. 8  Distal profiles in the {tree.replace('_', '-')} tree: "
                              f"{BANDS[band]} (blue arterial, red venous; dotted: "
                              f"capillaries)\nx: {axis}")


# --------------------------------------------------------------------------- Fig. 10


def _format_params(params: Mapping[str, float]) -> str:
    short = PARAMETER_LABELS

    def num(v: float) -> str:
        if v != 0 and not 1e-2 <= abs(v) < 1e4:
            e = math.floor(math.log10(abs(v)))
            return f"{v / 10 ** e:.3g}e{e}"
        return f"{v:.3g}"

    return ", ".join(f"{short.get(k, k)} = {num(v)}" for k, v in params.items())


def fig10(realisation: Mapping[str, Any], network=None, location: str = "mid") -> hv.Layout:
    """Fig. 10: one realisation: (a) MPA pressure (MPA flow when the realisation has no
    pressure) and (b)-(e) LIV, LSV, RIV, RSV flow, with S1, S2, D and A waves labelled
    (:func:`venous_flow_peaks`).

    Parameters
    ----------
    realisation : mapping
        'time' (128,) [s], 'flow' (27, 3, 128) [mL/s], optionally 'pressure' (27, 3, 128)
        [mmHg] and 'params' (name -> value).
    network : Network, optional
    location : str

    Returns
    -------
    holoviews.Layout
    """
    network = _network(network)
    names = list(network.names)
    loc = LOCATIONS.index(location)
    t = np.asarray(realisation["time"], dtype=float)
    flow = np.asarray(realisation["flow"], dtype=float)
    mpa = network.inflow
    te = _ejection_end(t, flow[mpa, loc])
    panels = []
    any_s2 = False
    if "pressure" in realisation:
        y, q = np.asarray(realisation["pressure"], dtype=float)[mpa, loc], "pressure"
    else:
        y, q = flow[mpa, loc], "flow"
    st = _Styles()
    c = hv.Curve((t, y), kdims=[_TIME], vdims=[_dim(f"mpa_{q}", _label(q))], group=st(
        "Curve", mpl={"color": ARTERY_COLOUR, "linewidth": 1.4},
        bk={"color": ARTERY_COLOUR, "line_width": 2}))
    panels.append(_panel(hv.Overlay([c]), f"(a) {names[mpa]} {q}", styles=st))
    ydim = _dim("vein_flow", _label("flow"))
    for k, v in enumerate(_vessel_sets(network)["large_veins"]):
        qv = flow[names.index(v), loc]
        c = hv.Curve((t, qv), kdims=[_TIME], vdims=[ydim], group=st(
            "Curve", mpl={"color": VEIN_COLOUR, "linewidth": 1.4},
            bk={"color": VEIN_COLOUR, "line_width": 2}))
        zero = hv.HLine(0.0, group=st("HLine", mpl={"color": "#999999", "linewidth": 0.6},
                                      bk={"color": "#999999", "line_width": 1}))
        layers = [c, zero]  # the first layer names the axes
        peaks = venous_flow_peaks(t, qv, te)
        any_s2 = any_s2 or "S2" in peaks
        if peaks:
            pts = list(peaks.values())
            s = hv.Scatter(pts, kdims=[_TIME], vdims=[ydim], group=st(
                "Scatter", mpl={"color": "black", "s": 12}, bk={"color": "black", "size": 6}))
            layers.append(s)
            lift = 0.07 * float(np.ptp(flow[[names.index(x) for x in
                                             _vessel_sets(network)["large_veins"]], loc]))
            for lab, (tp, qp) in peaks.items():
                dy = -lift if lab == "A" else lift
                txt = hv.Text(tp, qp + dy, lab, fontsize=8)
                layers.append(txt)
        panels.append(_panel(hv.Overlay(layers), f"({chr(98 + k)}) {v} flow", styles=st))
    n_s2 = realisation.get("n_veins_s1_s2")
    searched = realisation.get("n_searched")
    if n_s2 is None:  # a realisation not chosen by select_realisation: say what it shows
        title = "Fig. 10  One realisation" + (" with S1/S2 venous flow peaks" if any_s2 else
                                              ": venous flow waves (no S1/S2 pair)")
    elif n_s2 > 0:
        title = (f"Fig. 10  A realisation with S1 and S2 in {n_s2} of the 4 large veins"
                 + (f" (best of {searched} runs)" if searched else ""))
    else:
        title = ("Fig. 10  No realisation shows S1 and S2"
                 + (f" in any of {searched} runs" if searched else "")
                 + ": the run with the most venous waves")
    if realisation.get("params"):
        title += "\n" + _format_params(realisation["params"])
    return _layout(panels, 3, title)


# --------------------------------------------------------------------------- comparison


# --------------------------------------------------------------------------- rendering


def build_figures(surrogate, fig2_errors: Mapping | None, realisation: Mapping | None,
                  network=None, location: str = "mid",
                  tree: str = DEFAULT_TREE) -> dict[str, hv.Layout]:
    """All figures as HoloViews layouts, ``'fig02'`` ... ``'fig10'``.

    Figures whose input is None (``fig2_errors`` for Fig. 2, ``realisation`` for Fig. 10)
    are left out.
    """
    network = _network(network)
    figs: dict[str, hv.Layout] = {}
    if fig2_errors is not None:
        figs["fig02"] = fig2(fig2_errors)
    figs["fig03"] = fig3(surrogate, location=location)
    figs["fig04"] = fig4(surrogate, location=location, network=network)
    figs["fig05"] = fig5(surrogate, location=location, network=network)
    figs["fig06"] = fig6(surrogate, location=location, network=network)
    figs["fig07"] = fig7(surrogate, location=location, network=network)
    figs["fig08"] = fig8(surrogate, tree=tree)
    figs["fig09"] = fig9(surrogate)
    if realisation is not None:
        figs["fig10"] = fig10(realisation, network=network, location=location)
    return figs


def render_figures(surrogate, fig2_errors: Mapping | None, realisation: Mapping | None,
                   output_dir: str | Path, network=None, *, location: str = "mid",
                   tree: str = DEFAULT_TREE, dpi: int = _DPI, html: bool = True,
                   resources: str = "inline") -> list[Path]:
    """Write fig02 ... fig10 as PNG (matplotlib backend) and HTML (bokeh backend).

    Parameters
    ----------
    surrogate : Surrogate
    fig2_errors : mapping or None
        ``errors[degree][n_train][quantity][vessel]`` (see :func:`fig2`); None skips Fig. 2.
    realisation : mapping or None
        One run for Fig. 10 (see :func:`fig10`); None skips Fig. 10.
    output_dir : str or Path
        Created if missing.
    network : Network, optional
    location : str
        Location of the proximal quantities ('proximal', 'mid', 'distal').
    tree : str
        Tree of Fig. 8.
    dpi : int
        PNG resolution [1/inch].
    html : bool
        Also write the interactive HTML.
    resources : {'inline', 'cdn'}
        Bokeh resources of the HTML: inline works offline (about 3 MB per file).

    Returns
    -------
    list of Path
        The files written, PNG then HTML per figure.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = build_figures(surrogate, fig2_errors, realisation, network=network,
                         location=location, tree=tree)
    written: list[Path] = []
    for name, obj in figs.items():
        png = out / f"{name}.png"
        _save_png(obj, png, dpi)
        written.append(png)
        if html:
            page = out / f"{name}.html"
            hv.save(obj, page, backend="bokeh", resources=resources, title=name)
            written.append(page)
    return written


def _save_png(obj, path: Path, dpi: int) -> None:
    """Render with the matplotlib backend and save with a tight bounding box.

    HoloViews places the layout title (``suptitle``) without regard to the panel titles
    below it; it is lifted clear of them before saving.
    """
    import matplotlib.pyplot as plt

    # hv.render(obj) would build the whole plot twice (get_plot, then get_plot_state)
    fig = hv.renderer("matplotlib").get_plot(obj).state
    try:
        title = fig._suptitle
        if title is not None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            renderer = FigureCanvasAgg(fig).get_renderer()
            boxes = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
            top = max((b.y1 for b in boxes if b is not None), default=fig.bbox.y1)
            title.set_y(top / fig.bbox.height + 0.1 / fig.get_figheight())
            title.set_verticalalignment("bottom")
        fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.08, facecolor="white")
    finally:
        plt.close(fig)
