"""Figures 2-10 of Colebank & Chesler from a surrogate: HoloViews objects, PNG and HTML.

Every figure of the paper's Results section has a builder that takes a
:class:`~model.uq.surrogate.Surrogate` (or, for Figs. 2 and 10, the numbers it needs) and
returns a HoloViews :class:`~holoviews.Layout` carrying options for both the matplotlib
backend (publication PNG) and the bokeh backend (interactive HTML). :func:`render_figures`
writes all of them; :func:`comparison_rows` gives the numbers the paper quotes in its text,
side by side with the surrogate's.

==========  ============================================================================
figure      content (builder)
==========  ============================================================================
Fig. 2      validation MSE vs training size per degree, MPA and large veins (:func:`fig2`)
Fig. 3      mean +/- 1 sd of pressure, flow, WSS over the cycle: MPA, LPA, RPA (:func:`fig3`)
Fig. 4      the same in the four large veins LIV, LSV, RIV, RSV (:func:`fig4`)
Fig. 5      mean +/- 1 sd of FCW, FDW, BCW, BDW: arteries, veins, zoom (:func:`fig5`)
Fig. 6      generalized Sobol' indices of pressure, flow, WSS, CS: arteries, veins (:func:`fig6`)
Fig. 7      generalized Sobol' indices of the four wave types: arteries, veins (:func:`fig7`)
Fig. 8      distal profiles (mean +/- 1 sd) along the alpha and beta pathways (:func:`fig8`)
Fig. 9      distal generalized Sobol' indices, median and range over the trees (:func:`fig9`)
Fig. 10     one realisation with the S1/S2 systolic venous flow peaks (:func:`fig10`)
==========  ============================================================================

Conventions
-----------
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
* Fig. 8's x axis runs artery root (0) -> capillaries (1) -> vein root (2): the arterial
  profile at ``xi`` and the venous one at ``1 + xi``; the venous records already run from the
  smallest vein (point 0) to the vein root (point 49), so no reversal is needed.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import holoviews as hv
import holoviews.plotting.bokeh  # noqa: F401  (registers the bokeh backend's options)
import holoviews.plotting.mpl  # noqa: F401  (registers the matplotlib backend's options)
import numpy as np
from numpy.typing import ArrayLike, NDArray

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

#: Parameter labels for HTML (unicode; bokeh canvas text has no TeX without MathJax).
PARAMETER_LABELS: dict[str, str] = {
    "K_A": "K_A", "K_ST": "K_ST", "K_V": "K_V", "alpha": "α", "beta": "β",
    "lrr_A": "ℓrr,A", "lrr_V": "ℓrr,V", "r_min": "r_min",
}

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

#: Quantity -> (axis label, unit as displayed, record unit).
_QUANTITY = {
    "pressure": ("Pressure", "mmHg"),
    "flow": ("Flow", "mL/s"),
    "wss": ("WSS", "dyn/cm²"),
    "cs": ("CS", "%"),
}

#: Groups of Figs. 6 and 7, and of Fig. 9 (with display names).
PROXIMAL_GROUPS = ("pressure", "flow", "wss", "cs")
WAVE_GROUPS = ("fcw", "fdw", "bcw", "bdw")
DISTAL_GROUPS = ("distal_pressure", "distal_flow", "distal_wss", "distal_cs")

#: Wave-type colours of Fig. 5 (the paper's: FCW red, FEW cyan, BCW blue, BEW magenta).
WAVE_COLOURS: dict[str, str] = {"fcw": "#D62728", "fdw": "#17BECF", "bcw": "#1F4FD6",
                                "bdw": "#C71EC7"}
_WAVE_NAMES = {"fcw": "FCW", "fdw": "FDW", "bcw": "BCW", "bdw": "BDW"}

#: Records hold W/m^2; plots show kW/m^2 so that the ticks stay readable.
_W_PER_KW = 1e3

#: The paper's representative structured tree (Fig. 8: RIA-D1 with RIV-D1).
DEFAULT_TREE = "RIA_D1"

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


def _layout(panels: Sequence, cols: int, title: str, title_tex: str | None = None):
    """A titled layout without automatic sublabels (titles carry the paper's (a), (b)...);
    ``title_tex`` is the PNG's title where it differs (matplotlib mathtext)."""
    lay = hv.Layout(list(panels)).cols(cols)
    lay.opts(title=title if title_tex is None else title_tex, sublabel_format="",
             fig_inches=_MPL_IN, hspace=0.4, vspace=0.15, fontsize={"title": 11},
             backend="matplotlib")
    lay.opts(title=title, shared_axes=True, backend="bokeh")
    return lay


def _coords(surrogate, group: str, dim: str) -> list:
    return list(surrogate.layout[group]["coords"][dim])


def _network(network):
    if network is None:
        from .. import io

        network = io.load_network()
    return network


def _vessel_sets(network) -> dict[str, list[str]]:
    """Arteries, veins and the four large veins (left-atrial outlets), by name."""
    names = list(network.names)
    veins = np.asarray(network.is_vein, dtype=bool)
    return {
        "arteries": [n for n, v in zip(names, veins) if not v],
        "veins": [n for n, v in zip(names, veins) if v],
        "large_veins": [names[i] for i in np.asarray(network.la_outlets)],
    }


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


def _band(st: _Styles, x: NDArray, mean: NDArray, sd: NDArray, xdim, ydim, colour: str,
          label: str = "", floor: float | None = None):
    """Mean curve (black unless ``label``) over a shaded mean +/- sd band."""
    lower = np.asarray(sd, dtype=float)
    if floor is not None:
        # log axes: keep the lower edge positive (documented where used)
        lower = np.minimum(lower, np.asarray(mean) - floor * np.abs(mean))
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
_MSE_UNITS = {"pressure": "mmHg²", "flow": "(mL/s)²", "wss": "(dyn/cm²)²", "cs": "%²"}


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
    return _layout(panels, 2, "Fig. 2  PCE validation error (100 held-out runs) vs "
                              "training size and degree K")


def validation_errors(X_train: ArrayLike, train: Mapping[str, ArrayLike], X_val: ArrayLike,
                      val: Mapping[str, ArrayLike], degrees: Sequence[int] = (2, 3, 4),
                      sizes: Sequence[int] | None = None, vessels: Sequence[str] | None = None,
                      location: str = "mid", network=None,
                      bounds: Mapping[str, Sequence[float]] | None = None) -> dict:
    """The numbers of Fig. 2: per-vessel validation MSE of PCEs of growing training size.

    For every degree and training size ``n`` (the first ``n`` training runs) one
    per-output least-squares PCE (:func:`model.uq.pce.fit_pce`, as the paper's UQLab fits)
    is fitted to the pressure, flow, WSS and CS of the chosen vessels at one location and
    evaluated on the held-out runs. (A shipped surrogate is the POD projection of the same
    per-output fit, so its error differs only by the discarded POD energy.)

    Parameters
    ----------
    X_train, X_val : array_like, (n, 8)
        Training and held-out inputs, columns in the order of ``bounds``.
    train, val : mapping group -> array (n, ...)
        Their records (:func:`model.uq.ensemble.load_ensemble`): ``pressure``, ``flow``,
        ``wss`` (n, 27, 3, 128) and ``cs`` (n, 27, 3).
    degrees : sequence of int
        Total degrees K; a size below the number of basis terms is skipped.
    sizes : sequence of int, optional
        Training sizes (default ``[len(X_train)]``).
    vessels : sequence of str, optional
        Default: the MPA and the four large veins.
    location : str
        Location along each vessel ('proximal', 'mid', 'distal').
    network : Network, optional
    bounds : mapping, optional
        Uniform priors (default the paper's Table 2, :func:`model.params.bounds`).

    Returns
    -------
    dict
        ``errors[degree][n_train][quantity][vessel]``: mean over held-out runs (and, for
        the time series, over the 128 time points) of the squared error, paper eq. 35
        averaged over the output vector [unit^2].
    """
    from ..params import bounds as prior_bounds
    from .basis import n_terms
    from .pce import fit_pce

    network = _network(network)
    if vessels is None:
        vessels = [network.names[network.inflow]] + _vessel_sets(network)["large_veins"]
    bounds = dict(prior_bounds() if bounds is None else bounds)
    X_train = np.asarray(X_train, dtype=float)
    X_val = np.asarray(X_val, dtype=float)
    sizes = [len(X_train)] if sizes is None else [int(n) for n in sizes]
    loc = ["proximal", "mid", "distal"].index(location)
    vidx = [list(network.names).index(v) for v in vessels]

    def outputs(rec: Mapping[str, ArrayLike]) -> tuple[NDArray, list[slice]]:
        # (n, vessels, [time]) per quantity, flattened side by side
        parts = [np.asarray(rec[q])[:, vidx, loc] for q in PROXIMAL_GROUPS]
        cols, offset, slices = [], 0, []
        for part in parts:
            flat = part.reshape(len(part), -1)
            cols.append(flat)
            slices.append(slice(offset, offset + flat.shape[1]))
            offset += flat.shape[1]
        return np.concatenate(cols, axis=1).astype(np.float64), slices

    Y, slices = outputs(train)
    Yv, _ = outputs(val)
    out: dict = {}
    for d in degrees:
        for n in sizes:
            if n > len(X_train) or n < n_terms(X_train.shape[1], d):
                continue
            pce = fit_pce(X_train[:n], Y[:n], bounds, d, names=list(bounds))
            sq = (pce.predict(X_val, check=False) - Yv) ** 2
            row: dict = {}
            for q, sl in zip(PROXIMAL_GROUPS, slices):
                per = sq[:, sl].reshape(len(X_val), len(vessels), -1)
                row[q] = {v: float(per[:, i].mean()) for i, v in enumerate(vessels)}
            out.setdefault(d, {})[n] = row
    return out


# --------------------------------------------------------------------------- Figs. 3, 4


def uncertainty_bands(surrogate, vessels: Sequence[str], colour: str, *,
                      quantities: Sequence[str] = ("pressure", "flow", "wss"),
                      location: str = "mid", title: str = "") -> hv.Layout:
    """Mean (black) and mean +/- 1 sd (shaded) over the cycle, vessels by quantities.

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

    Returns
    -------
    holoviews.Layout
    """
    t = np.asarray(_coords(surrogate, quantities[0], "time"), dtype=float)
    panels = []
    for r, q in enumerate(quantities):
        ydim = _dim(q, _label(q))
        for c, v in enumerate(vessels):
            mean, sd = _select(surrogate, q, vessel=v, location=location)
            st = _Styles()
            ov = _band(st, t, mean, sd, _TIME, ydim, colour)
            _panel(ov, f"({chr(97 + c)}) {v}" if r == 0 else "", styles=st,
                   xlabel=None if r == len(quantities) - 1 else "")
            panels.append(ov)
    return _layout(panels, len(vessels), title)


def fig3(surrogate, vessels: Sequence[str] = ("MPA", "LPA", "RPA"),
         location: str = "mid") -> hv.Layout:
    """Fig. 3: pressure, flow and WSS (rows) in the MPA, LPA and RPA (columns), mean
    (black) +/- 1 sd (blue).

    Parameters
    ----------
    surrogate : Surrogate
    vessels : sequence of str
    location : str
        'proximal', 'mid' or 'distal' along each vessel.
    """
    return uncertainty_bands(surrogate, vessels, ARTERY_COLOUR, location=location,
                             title=f"Fig. 3  Proximal arteries ({location}): mean ± 1 sd")


def fig4(surrogate, vessels: Sequence[str] | None = None, location: str = "mid",
         network=None) -> hv.Layout:
    """Fig. 4: pressure, flow and WSS in the four large veins, mean (black) +/- 1 sd (red).

    Parameters
    ----------
    surrogate : Surrogate
    vessels : sequence of str, optional
        Default: the left-atrial outlets of the network (LIV, LSV, RIV, RSV).
    location : str
    network : Network, optional
    """
    if vessels is None:
        vessels = _vessel_sets(_network(network))["large_veins"]
    return uncertainty_bands(surrogate, vessels, VEIN_COLOUR, location=location,
                             title=f"Fig. 4  Proximal veins ({location}): mean ± 1 sd")


# --------------------------------------------------------------------------- Fig. 5


def _wave_panel(surrogate, vessel: str, location: str, ydim, title: str, legend: bool,
                ylim: tuple | None, xlabel: str | None = None):
    t = np.asarray(_coords(surrogate, "fcw", "interval"), dtype=float)
    dt = float(np.diff(t).mean()) if t.size > 1 else 0.0
    t = t + 0.5 * dt  # an interval's intensity belongs to its midpoint
    layers = []
    st = _Styles()
    for w in WAVE_GROUPS:
        mean, sd = _select(surrogate, w, vessel=vessel, location=location)
        layers.append(_band(st, t, mean / _W_PER_KW, sd / _W_PER_KW, _TIME, ydim,
                            WAVE_COLOURS[w], label=_WAVE_NAMES[w]))
    ov = hv.Overlay(layers)
    _panel(ov, title, styles=st, legend=legend, ylim=ylim, xlabel=xlabel)
    return ov


def _wave_limits(surrogate, vessels: Sequence[str], location: str) -> tuple[float, float]:
    lo, hi = 0.0, 0.0
    for v in vessels:
        for w in WAVE_GROUPS:
            mean, sd = _select(surrogate, w, vessel=v, location=location)
            lo = min(lo, float(np.min(mean - sd)))
            hi = max(hi, float(np.max(mean + sd)))
    pad = 0.05 * (hi - lo)
    return (lo - pad) / _W_PER_KW, (hi + pad) / _W_PER_KW


def fig5(surrogate, arteries: Sequence[str] = ("MPA", "LPA", "RPA"),
         veins: Sequence[str] | None = None, zoom: Sequence[str] | None = ("LSV", "RIV", "RSV"),
         location: str = "mid", network=None) -> hv.Layout:
    """Fig. 5: wave intensities (mean +/- 1 sd) of FCW, FDW, BCW and BDW.

    Row (a) the first three arteries, (b) the four large veins on one scale, (c) a zoom on
    ``zoom`` (the paper: LSV, RIV, RSV, whose waves are small next to the LIV's).

    Parameters
    ----------
    surrogate : Surrogate
    arteries, veins, zoom : sequence of str
        ``veins`` defaults to the network's large veins; ``zoom=None`` leaves row (c) out.
    location : str
    network : Network, optional

    Returns
    -------
    holoviews.Layout
        Intensities in kW/m^2 at interval midpoints; the paper's FEW/BEW are FDW/BDW.
    """
    if veins is None:
        veins = _vessel_sets(_network(network))["large_veins"]
    label = "Wave intensity [kW/m²]"
    cols = max(len(arteries), len(veins), len(zoom or ()))
    panels: list = []
    rows = [("a", arteries, _dim("wi_art", label)), ("b", veins, _dim("wi_ven", label))]
    if zoom:
        rows.append(("c", zoom, _dim("wi_zoom", label)))
    for letter, vessels, ydim in rows:
        ylim = _wave_limits(surrogate, vessels, location)
        row = [_wave_panel(surrogate, v, location, ydim,
                           f"({letter}) {v}" + (" (zoom)" if letter == "c" else ""),
                           legend=(letter == "a" and i == 0), ylim=ylim,
                           xlabel=None if letter == rows[-1][0] else "")
               for i, v in enumerate(vessels)]
        if letter == "c":
            # put each zoom under its vessel in row (b)
            slots: list = [hv.Empty() for _ in range(cols)]
            for v, p in zip(vessels, row):
                slots[list(veins).index(v) if v in veins else row.index(p)] = p
            row = slots
        panels += row + [hv.Empty() for _ in range(cols - len(row))]
    return _layout(panels, cols, f"Fig. 5  Wave intensity ({location}): mean ± 1 sd")


# --------------------------------------------------------------------------- Figs. 6, 7, 9


@dataclass(frozen=True)
class IndexSummary:
    """Median and range of first-order and total Sobol' indices over a set of outputs.

    Attributes
    ----------
    names : tuple of str
        The parameters (rows of every array).
    first, total : ndarray, (n_params, n_items)
        The indices per parameter and item (vessel or tree) [-].
    items : tuple of str
        The vessels or trees, columns of ``first``/``total``; items whose output has no
        variance (NaN indices) are left out.
    """

    names: tuple[str, ...]
    first: NDArray[np.float64]
    total: NDArray[np.float64]
    items: tuple[str, ...]

    @staticmethod
    def of(names: Sequence[str], first: ArrayLike, total: ArrayLike,
           items: Sequence[str]) -> IndexSummary:
        """Summary of (n_params, n_items) index arrays, dropping items with NaN indices."""
        first = np.asarray(first, dtype=float)
        total = np.asarray(total, dtype=float)
        keep = np.isfinite(first).all(axis=0) & np.isfinite(total).all(axis=0)
        return IndexSummary(tuple(names), first[:, keep], total[:, keep],
                            tuple(i for i, k in zip(items, keep) if k))

    def _stat(self, a: NDArray, fn) -> NDArray:
        if a.shape[1] == 0:
            return np.full(a.shape[0], np.nan)
        return fn(a, axis=1)

    @property
    def first_median(self) -> NDArray:
        return self._stat(self.first, np.median)

    @property
    def first_min(self) -> NDArray:
        return self._stat(self.first, np.min)

    @property
    def first_max(self) -> NDArray:
        return self._stat(self.first, np.max)

    @property
    def total_median(self) -> NDArray:
        return self._stat(self.total, np.median)

    @property
    def total_min(self) -> NDArray:
        return self._stat(self.total, np.min)

    @property
    def total_max(self) -> NDArray:
        return self._stat(self.total, np.max)

    def ranking(self, by: str = "total") -> list[str]:
        """Parameters by decreasing median index (``by`` 'total' or 'first')."""
        med = self.total_median if by == "total" else self.first_median
        return [self.names[i] for i in np.argsort(-np.nan_to_num(med, nan=-1.0),
                                                  kind="stable")]


def _indices(surrogate, group: str, location: str) -> tuple[NDArray, NDArray]:
    """(8, vessels) first and total indices of a proximal group at one location."""
    dims = surrogate.layout[group]["dims"]
    series_axis = next((d for d in ("time", "interval") if d in dims), None)
    if series_axis is None:  # scalar per vessel (CS): ordinary indices
        return surrogate.sobol(group, location=location)
    g = surrogate.generalized(group, axis=series_axis, location=location)
    return np.asarray(g.first), np.asarray(g.total)


def proximal_index_summary(surrogate, group: str, vessels: Sequence[str],
                           location: str = "mid") -> IndexSummary:
    """Sobol' indices of a proximal group over a set of vessels (the bars of Figs. 6, 7).

    Time series (pressure, flow, WSS, the wave intensities) use the generalized indices at
    the end of the cycle (paper eq. 30); CS (one number per vessel) ordinary indices.

    Parameters
    ----------
    surrogate : Surrogate
    group : str
        'pressure', 'flow', 'wss', 'cs', 'fcw', 'fdw', 'bcw' or 'bdw'.
    vessels : sequence of str
    location : str
    """
    first, total = _indices(surrogate, group, location)
    labels = _coords(surrogate, group, "vessel")
    idx = [labels.index(v) for v in vessels]
    return IndexSummary.of(surrogate.names, first[:, idx], total[:, idx], vessels)


def distal_index_summary(surrogate, group: str, side: str, pathway: str) -> IndexSummary:
    """Generalized Sobol' indices along a distal pathway over the eight trees (Fig. 9).

    The indices of each tree's 50-point profile are the generalized ones of eq. 30 with the
    normalised position ``xi`` in place of time (variance-weighted over the pathway).

    Parameters
    ----------
    surrogate : Surrogate
    group : str
        'distal_pressure', 'distal_flow', 'distal_wss' or 'distal_cs'.
    side : str
        'arterial' or 'venous'.
    pathway : str
        'alpha' or 'beta'.
    """
    g = surrogate.generalized(group, axis="point", side=side, pathway=pathway)
    return IndexSummary.of(surrogate.names, g.first, g.total, _coords(surrogate, group, "tree"))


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


def fig9(surrogate) -> hv.Layout:
    """Fig. 9: generalized Sobol' indices of the distal pressure, flow, WSS and CS along the
    pathway (``point`` axis), median and range over the eight trees: (a) alpha arteries,
    (b) beta arteries, (c) alpha veins, (d) beta veins.

    Parameters
    ----------
    surrogate : Surrogate
    """
    panels = []
    cases = (("a", "arterial", "alpha"), ("b", "arterial", "beta"),
             ("c", "venous", "alpha"), ("d", "venous", "beta"))
    for letter, side, pathway in cases:
        kind = "arteries" if side == "arterial" else "veins"
        for g in DISTAL_GROUPS:
            s = distal_index_summary(surrogate, g, side, pathway)
            q = _QUANTITY[g.removeprefix("distal_")][0]
            panels.append(sobol_bars(
                s, f"({letter}) {q}, {'α' if pathway == 'alpha' else 'β'} {kind}"))
    title = ("Fig. 9  Generalized Sobol' indices along the distal pathways: median (bars) "
             "and range (whiskers) over the 8 trees")
    return _layout(panels, len(DISTAL_GROUPS), title + _BAR_KEY, title + _BAR_KEY_TEX)


# --------------------------------------------------------------------------- Fig. 8


def fig8(surrogate, tree: str = DEFAULT_TREE, *, log_flow: bool = False) -> hv.Layout:
    """Fig. 8: distal profiles (mean +/- 1 sd) in one structured tree, (a) alpha and (b)
    beta pathway; rows pressure, flow, WSS and CS.

    The x axis runs artery root (0) -> capillaries (1, dotted line) -> vein root (2): the
    arterial profile (blue band) at ``xi`` and the venous one (red band) at ``1 + xi``.

    Parameters
    ----------
    surrogate : Surrogate
    tree : str
        Terminal artery of the tree (the paper's RIA-D1, default).
    log_flow : bool
        Log axis for the flow, which falls by about five decades to the capillaries; the
        lower band edge is then clipped at 1 % of the mean.

    Returns
    -------
    holoviews.Layout
    """
    xi = np.asarray(_coords(surrogate, "distal_pressure", "point"), dtype=float)
    xdim = _dim("xi", "Position along pathway [–]")
    ticks = [(0.0, "artery root"), (1.0, "capillaries"), (2.0, "vein root")]
    panels = []
    for r, g in enumerate(DISTAL_GROUPS):
        q = g.removeprefix("distal_")
        ydim = _dim(g, _label(q))
        log = log_flow and q == "flow"
        for c, pathway in enumerate(("alpha", "beta")):
            layers = []
            st = _Styles()
            for side, colour, offset in (("arterial", ARTERY_COLOUR, 0.0),
                                         ("venous", VEIN_COLOUR, 1.0)):
                mean, sd = _select(surrogate, g, tree=tree, side=side, pathway=pathway)
                layers.append(_band(st, xi + offset, mean, sd, xdim, ydim, colour,
                                    floor=0.01 if log else None))
            vline = hv.VLine(1.0, group=st(
                "VLine", mpl={"color": "black", "linestyle": ":", "linewidth": 1},
                bk={"color": "black", "line_dash": "dotted", "line_width": 1.5}))
            ov = hv.Overlay([*layers, vline])
            title = f"({chr(97 + c)}) {'α' if pathway == 'alpha' else 'β'} pathway" if r == 0 \
                else ""
            _panel(ov, title, styles=st, logy=log, xticks=ticks,
                   xlabel=None if r == len(DISTAL_GROUPS) - 1 else "")
            panels.append(ov)
    return _layout(panels, 2, f"Fig. 8  Distal profiles in the {tree.replace('_', '-')} tree: "
                              "mean ± 1 sd (blue arterial, red venous)")


# --------------------------------------------------------------------------- Fig. 10


def venous_flow_peaks(time: ArrayLike, flow: ArrayLike, ejection_end: float | None = None,
                      prominence: float = 0.04) -> dict[str, tuple[float, float]]:
    """Label the S1, S2, D and A waves of a pulmonary venous flow curve by peak picking.

    Prominent maxima (``scipy.signal.find_peaks``, prominence a fraction of the peak-to-peak
    range) in the first 8 % of the cycle are the previous beat's A-wave recovery and are
    ignored. D is the last maximum after ventricular ejection; the maxima before it are
    systolic: the first two are S1 and S2 (one alone is "S"). A is the minimum after D (the
    atrial-contraction reversal).

    Parameters
    ----------
    time : array_like, (n,)
        One cycle [s].
    flow : array_like, (n,)
        Venous flow towards the heart [mL/s].
    ejection_end : float, optional
        End of ventricular ejection [s] (e.g. where MPA flow falls below 10 % of its peak);
        default 45 % of the cycle.
    prominence : float
        Minimal prominence as a fraction of the flow's range [-].

    Returns
    -------
    dict
        label -> (time [s], flow [mL/s]) for the waves found, in the order S1/S, S2, D, A.
    """
    from scipy.signal import find_peaks

    t = np.asarray(time, dtype=float)
    q = np.asarray(flow, dtype=float)
    span = float(np.ptp(q))
    if span == 0.0:
        return {}
    t0, period = float(t[0]), float(t[-1] - t[0])
    if ejection_end is None:
        ejection_end = t0 + 0.45 * period
    peaks, _ = find_peaks(q, prominence=prominence * span)
    peaks = [int(p) for p in peaks if t[p] > t0 + 0.08 * period]
    out: dict[str, tuple[float, float]] = {}
    late = [p for p in peaks if t[p] > ejection_end]
    d = late[-1] if late else None
    systolic = [p for p in peaks if d is None or p < d]
    if len(systolic) >= 2:
        out["S1"] = (float(t[systolic[0]]), float(q[systolic[0]]))
        out["S2"] = (float(t[systolic[1]]), float(q[systolic[1]]))
    elif systolic:
        out["S"] = (float(t[systolic[0]]), float(q[systolic[0]]))
    if d is not None:
        out["D"] = (float(t[d]), float(q[d]))
        a = d + int(np.argmin(q[d:]))
        if a > d and q[a] < q[d]:
            out["A"] = (float(t[a]), float(q[a]))
    return out


def _ejection_end(t: NDArray, q_mpa: NDArray) -> float:
    k = int(np.argmax(q_mpa))
    below = np.flatnonzero(q_mpa[k:] < 0.1 * q_mpa[k])
    return float(t[k + below[0]]) if below.size else float(t[0] + 0.45 * (t[-1] - t[0]))


def select_realisation(X: ArrayLike, records: Mapping[str, ArrayLike], names: Sequence[str],
                       time: ArrayLike, network=None, location: str = "mid") -> dict:
    """The run whose large-vein flows show S1 and S2 in the most veins (for Fig. 10).

    Parameters
    ----------
    X : array_like, (n, 8)
        Inputs of the runs.
    records : mapping
        At least ``flow`` (n, 27, 3, 128) [mL/s]; ``pressure`` is passed on when present.
    names : sequence of str
        Parameter names (columns of X).
    time : array_like, (128,)
        Record times [s].
    network : Network, optional
    location : str

    Returns
    -------
    dict
        A realisation for :func:`fig10`: 'time', 'flow' (27, 3, 128), 'pressure' if given,
        'params', and 'index' (row of X).
    """
    network = _network(network)
    t = np.asarray(time, dtype=float)
    flow = np.asarray(records["flow"])
    loc = ["proximal", "mid", "distal"].index(location)
    veins = [list(network.names).index(v) for v in _vessel_sets(network)["large_veins"]]
    mpa = network.inflow
    scores = []
    for k in range(len(flow)):
        te = _ejection_end(t, flow[k, mpa, loc])
        found = [venous_flow_peaks(t, flow[k, v, loc], te) for v in veins]
        scores.append(sum("S2" in f for f in found) * 10 + sum(len(f) for f in found))
    best = int(np.argmax(scores))
    out = {"time": t, "flow": flow[best], "index": best,
           "params": {n: float(x) for n, x in zip(names, np.asarray(X)[best])}}
    if "pressure" in records:
        out["pressure"] = np.asarray(records["pressure"])[best]
    return out


def _format_params(params: Mapping[str, float]) -> str:
    short = {"K_A": "K_A", "K_ST": "K_ST", "K_V": "K_V", "alpha": "α", "beta": "β",
             "lrr_A": "ℓrr,A", "lrr_V": "ℓrr,V", "r_min": "r_min"}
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
    loc = ["proximal", "mid", "distal"].index(location)
    t = np.asarray(realisation["time"], dtype=float)
    flow = np.asarray(realisation["flow"], dtype=float)
    mpa = network.inflow
    te = _ejection_end(t, flow[mpa, loc])
    panels = []
    any_s1 = False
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
        any_s1 = any_s1 or "S1" in peaks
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
    title = "Fig. 10  One realisation" + (" with S1/S2 venous flow peaks" if any_s1 else
                                          ": venous flow waves")
    if realisation.get("params"):
        title += "\n" + _format_params(realisation["params"])
    return _layout(panels, 3, title)


# --------------------------------------------------------------------------- comparison


def _rng(a: ArrayLike, fmt: str = "{:.3g}") -> str:
    a = np.asarray(a, dtype=float)
    lo, hi = float(np.min(a)), float(np.max(a))
    return fmt.format(lo) if math.isclose(lo, hi, rel_tol=5e-3, abs_tol=1e-12) \
        else f"{fmt.format(lo)}–{fmt.format(hi)}"


def comparison_rows(surrogate, network=None, location: str = "mid",
                    tree: str | None = None) -> list[dict[str, Any]]:
    """The surrogate's numbers next to those the paper quotes in its Results text.

    Parameters
    ----------
    surrogate : Surrogate
    network : Network, optional
    location : str
        Location of the proximal quantities.
    tree : str, optional
        Limit the distal rows to one tree (default: the range over all eight).

    Returns
    -------
    list of dict
        ``quantity``, ``ours`` and ``paper`` (display strings), ``unit`` and ``value``
        (the numbers behind ``ours``: a (min, max) pair, or for the rankings the parameter
        names by decreasing median total index). The rows:

        * proximal arterial / venous CS mean and sd, range over the vessels [%];
        * proximal arterial pressure sd: the sd over the cycle, its range over time and
          arteries (min over time of the smallest to the max over time of the largest)
          [mmHg], and the time-max sd alone;
        * distal arterial pressure sd at the tree root (point 0) [mmHg];
        * distal arterial WSS mean at the capillary end (point 49), alpha and beta
          [dyn/cm^2];
        * distal CS mean root -> capillary, arterial (points 0 -> 49) and venous
          (points 49 -> 0), both pathways [%]; the paper's "8-2 % in the arterial beds to
          4-1 % in the venous beds" reads along its Fig. 8 (artery root -> capillaries ->
          vein root), so its venous root -> capillary is 1 -> 4;
        * the rankings by median total index: proximal arterial pressure (generalized
          over time) and proximal venous CS (ordinary).
    """
    sets = _vessel_sets(_network(network))
    m, s = surrogate.mean, surrogate.sd
    vessels = _coords(surrogate, "cs", "vessel")
    loc = _coords(surrogate, "cs", "location").index(location)
    art = [vessels.index(v) for v in sets["arteries"]]
    ven = [vessels.index(v) for v in sets["veins"]]
    trees = _coords(surrogate, "distal_cs", "tree")
    tsel = [trees.index(tree)] if tree is not None else list(range(len(trees)))
    cs_m, cs_s = np.asarray(m["cs"])[:, loc], np.asarray(s["cs"])[:, loc]
    p_sd = np.asarray(s["pressure"])[art, loc]
    dp_sd = np.asarray(s["distal_pressure"])[tsel, 0, :, 0]
    dw = np.asarray(m["distal_wss"])[tsel]
    dcs = np.asarray(m["distal_cs"])[tsel]
    rows: list[dict[str, Any]] = []

    def row(quantity, value, paper, unit, fmt="{:.3g}"):
        if isinstance(value, tuple) and len(value) == 2 and not isinstance(value[0], str):
            ours = _rng(value, fmt)
        else:
            ours = value if isinstance(value, str) else str(value)
        rows.append({"quantity": quantity, "ours": ours, "paper": paper, "unit": unit,
                     "value": value})

    def mm(a):
        return (float(np.min(a)), float(np.max(a)))

    row("Proximal arterial CS, mean (range over arteries)", mm(cs_m[art]), "4.3–4.5", "%")
    row("Proximal arterial CS, sd", mm(cs_s[art]), "0.25", "%")
    row("Proximal venous CS, mean (range over veins)", mm(cs_m[ven]), "1.2–1.3", "%")
    row("Proximal venous CS, sd", mm(cs_s[ven]), "0.02–0.03", "%")
    row("Proximal arterial pressure sd over the cycle (range over time and arteries)",
        mm(p_sd), "20–35", "mmHg", "{:.1f}")
    row("Proximal arterial pressure sd, time-max (range over arteries)",
        mm(p_sd.max(axis=-1)), "≈35", "mmHg", "{:.1f}")
    row("Distal arterial pressure sd at the tree root", mm(dp_sd), "20–25", "mmHg", "{:.1f}")
    row("Distal arterial WSS at the capillary end, α pathway", mm(dw[:, 0, 0, -1]), "≈15",
        "dyn/cm²", "{:.1f}")
    row("Distal arterial WSS at the capillary end, β pathway", mm(dw[:, 0, 1, -1]), "60–65",
        "dyn/cm²", "{:.1f}")
    art_root, art_cap = mm(dcs[:, 0, :, 0]), mm(dcs[:, 0, :, -1])
    ven_root, ven_cap = mm(dcs[:, 1, :, -1]), mm(dcs[:, 1, :, 0])
    rows.append({"quantity": "Distal arterial CS, root → capillary (α and β)",
                 "ours": f"{_rng(art_root)} → {_rng(art_cap)}", "paper": "8 → 2", "unit": "%",
                 "value": (art_root, art_cap)})
    rows.append({"quantity": "Distal venous CS, root → capillary (α and β)",
                 "ours": f"{_rng(ven_root)} → {_rng(ven_cap)}", "paper": "1 → 4",
                 "unit": "%", "value": (ven_root, ven_cap)})
    rank_p = proximal_index_summary(surrogate, "pressure", sets["arteries"], location).ranking()
    rank_cs = proximal_index_summary(surrogate, "cs", sets["veins"], location).ranking()
    row("Ranking by total index, proximal arterial pressure (generalized)",
        " > ".join(PARAMETER_LABELS[n] for n in rank_p[:4]),
        "α, β first; then r_min, ℓrr,A, ℓrr,V", "–")
    rows[-1]["value"] = tuple(rank_p)
    row("Ranking by total index, proximal venous CS",
        " > ".join(PARAMETER_LABELS[n] for n in rank_cs[:3]), "K_V dominates", "–")
    rows[-1]["value"] = tuple(rank_cs)
    return rows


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
