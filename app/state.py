"""Dashboard logic without a user interface: parameters, scenarios, URL state, readouts.

Everything here is plain Python and numpy, so it is tested without Panel or a browser
(``tests/app/test_state.py``). :mod:`app.dashboard` only wires these functions to widgets.

Contents
--------
* :data:`SCENARIOS` -- teaching presets of the eight parameters, each with a sentence.
* :func:`slider_step` -- a round step that lands on the bounds and the nominal value.
* :class:`ViewState` with :meth:`ViewState.from_query` / :meth:`ViewState.to_query` -- the
  URL query string <-> the view (parameters, surrogate, scenario, vessel, tree); bad values
  are clamped or ignored with a message, never raised.
* :func:`compute_readout` -- systolic/diastolic/mean PA pressure, cardiac output, PVR, CS and
  WSS from a prediction or a solver record.
* :func:`rms_errors` -- surrogate vs full-solver error per quantity.
* :func:`prediction_csv` -- a prediction as a tidy CSV text.
* :func:`vessel_trees` -- the structured trees fed (arteries) or drained (veins) by a vessel.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from model.labels import DEFAULT_TREE, LOCATIONS, QUANTITIES, UNIT_DISPLAY
from model.params import NAMES, SPECS
from model.units import DYN_PER_MMHG

__all__ = [
    "CUSTOM",
    "DEFAULT_TREE",
    "ERROR_QUANTITIES",
    "UNIT_DISPLAY",
    "LOCATIONS",
    "MODELS",
    "SCENARIOS",
    "SENSITIVITY_QUANTITIES",
    "ErrorSummary",
    "Readout",
    "ReadoutError",
    "Scenario",
    "ViewState",
    "band_coverage",
    "compute_readout",
    "compute_readout_error",
    "dyn_s_cm5_per_wood",
    "format_errors",
    "match_scenario",
    "prediction_csv",
    "quote",
    "read_query",
    "rms_errors",
    "slider_step",
    "vessel_trees",
]

#: Surrogate presets the dashboard knows, in the order offered.
MODELS: tuple[str, ...] = ("corrected", "reference")

#: Quantities offered for the Sobol' bars: name -> (label, unit) (``model.labels``).
SENSITIVITY_QUANTITIES: dict[str, tuple[str, str]] = dict(QUANTITIES)

#: mL/s -> L/min.
_L_MIN_PER_ML_S = 60.0 / 1000.0


def dyn_s_cm5_per_wood() -> float:
    """dyn s cm^-5 in one Wood unit (mmHg min/L): 1333.22 * 60 / 1000 = 79.99."""
    return DYN_PER_MMHG / (1000.0 / 60.0)


# --------------------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Scenario:
    """A named parameter point for teaching.

    Parameters
    ----------
    label : str
        Name shown in the selector.
    description : str
        One or two sentences: what is changed and what to look for.
    values : mapping name -> float
        Parameters that differ from the nominal point. [units of ``model.params``]
    """

    label: str
    description: str
    values: Mapping[str, float] = field(default_factory=dict)

    def apply(self, nominal: Mapping[str, float],
              bounds: Mapping[str, tuple[float, float]]) -> dict[str, float]:
        """The full parameter point: nominal values overridden, clipped to ``bounds``."""
        point = {k: float(v) for k, v in nominal.items()}
        for name, value in self.values.items():
            lo, hi = bounds[name]
            point[name] = min(max(float(value), lo), hi)
        return point


#: Teaching scenarios. Values stay inside the Table-2 priors (the surrogates' range), near
#: the bounds so that the effect is visible.
SCENARIOS: dict[str, Scenario] = {
    "nominal": Scenario(
        "Nominal",
        "The paper's nominal parameters (Table 2): a normotensive adult lung with mean PA "
        "pressure near 10-15 mmHg."),
    "rarefaction": Scenario(
        "Microvascular rarefaction",
        "Lower radius scaling factors alpha and beta narrow every daughter vessel of the "
        "structured trees, so fewer, smaller microvessels carry the flow: distal resistance "
        "and mean PA pressure rise, as in pre-capillary pulmonary hypertension.",
        {"alpha": 0.81, "beta": 0.61}),
    "distal_remodelling": Scenario(
        "Distal remodelling",
        "A larger minimum radius r_min ends the structured trees at bigger vessels, as if the "
        "smallest arterioles and venules were lost to remodelling: watch the distal profiles "
        "and the capillary pressure.",
        {"r_min": 0.0098}),
    "stiff_arteries": Scenario(
        "Stiffened proximal arteries",
        "A high K_A stiffens the 15 large arteries: pulse pressure and wave speed rise and "
        "reflected waves return earlier (larger backward waves), as in proximal arterial "
        "stiffening in pulmonary hypertension.",
        {"K_A": 1.0e6}),
    "stiff_veins": Scenario(
        "Stiffened proximal veins",
        "A high K_V stiffens the 12 large veins, as in venous injury after left heart failure "
        "(post-capillary disease): venous pulsatility and wave reflection change while mean "
        "pressures barely move.",
        {"K_V": 1.08e6}),
    "stiff_microvessels": Scenario(
        "Stiffened microvessels",
        "A high K_ST stiffens every structured-tree vessel, arterial and venous: the distal "
        "vessels stretch less (lower distal CS) and the impedance seen by the large vessels "
        "changes.",
        {"K_ST": 3.2e5}),
}

#: Selector value meaning "edited by hand".
CUSTOM = "custom"


def match_scenario(point: Mapping[str, float], nominal: Mapping[str, float],
                   bounds: Mapping[str, tuple[float, float]], rtol: float = 1e-9) -> str:
    """Key of the scenario that ``point`` equals, or ``'custom'``."""
    for key, scenario in SCENARIOS.items():
        target = scenario.apply(nominal, bounds)
        if all(math.isclose(float(point[k]), target[k], rel_tol=rtol, abs_tol=0.0)
               for k in target):
            return key
    return CUSTOM


# --------------------------------------------------------------------------- sliders


def slider_step(lower: float, upper: float, nominal: float | None = None,
                min_steps: int = 50, max_steps: int = 250) -> float:
    """A round slider step (1, 2, 2.5 or 5 x 10^k) that lands on the bounds and the nominal.

    Parameters
    ----------
    lower, upper : float
        Slider range. [parameter unit]
    nominal : float, optional
        A value that must be a whole number of steps from ``lower`` as well.
    min_steps, max_steps : int
        Wanted number of steps across the range.

    Returns
    -------
    float
        The coarsest round step with between ``min_steps`` and ``max_steps`` steps that
        divides the range (and ``nominal - lower``); else ``(upper - lower) / 100``.

    Examples
    --------
    >>> slider_step(5.6e5, 1.04e6, 7.0e5)
    5000.0
    >>> slider_step(0.001, 0.01, 0.0085)
    0.0001
    """
    span = upper - lower
    if not span > 0:
        raise ValueError(f"slider range [{lower}, {upper}] is empty")
    targets = [upper - lower] + ([nominal - lower] if nominal is not None else [])
    exponent = math.floor(math.log10(span / min_steps))
    candidates = []
    for e in range(exponent, exponent - 4, -1):
        for mantissa in (5.0, 2.5, 2.0, 1.0):
            step = float(f"{mantissa}e{e}")
            n = span / step
            if min_steps <= n + 1e-9 and n <= max_steps + 1e-9:
                candidates.append(step)
    for step in sorted(candidates, reverse=True):
        if all(abs(t / step - round(t / step)) < 1e-6 for t in targets):
            return step
    return span / 100.0


# --------------------------------------------------------------------------- URL state


def _short(value: float) -> str:
    """4 significant digits, exponent without '+0' padding: 7e5, 0.92, 1.05e6."""
    text = f"{value:.4g}"
    return text.replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _unit(name: str) -> str:
    unit = SPECS[name].unit
    return "" if unit == "-" else " " + UNIT_DISPLAY.get(unit, unit)


#: Longest query string read (characters after '?'); a longer one is ignored whole. A full
#: view link is about 250 characters.
MAX_QUERY_CHARS = 16384
#: Longest value of one key that is read; longer values are ignored with a notice.
MAX_VALUE_CHARS = 64
#: Most key=value fields read from one query string.
MAX_FIELDS = 40
#: Characters of user text quoted in a notice.
_QUOTE_CHARS = 32


def quote(text: str, limit: int = _QUOTE_CHARS) -> str:
    """``repr`` of user text for a notice, shortened to ``limit`` characters (with '…').

    The result is plain text: callers that render it as HTML must escape it
    (``app.dashboard`` shows notices as escaped text, never as Markdown or HTML).

    Examples
    --------
    >>> quote("abc")
    "'abc'"
    >>> quote("1" * 100)
    "'11111111111111111111111111111111…' (100 characters)"
    """
    text = str(text)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}"[:-1] + f"…' ({len(text)} characters)"


def read_query(search: str) -> tuple[dict[str, str], list[str]]:
    """The app's own reader of a URL query string: bounded, never raises.

    Parameters
    ----------
    search : str
        ``location.search`` (with or without the leading ``'?'``).

    Returns
    -------
    query : dict str -> str
        Raw values by key. A repeated key keeps its first value; values longer than
        :data:`MAX_VALUE_CHARS`, fields beyond :data:`MAX_FIELDS` and a query string longer
        than :data:`MAX_QUERY_CHARS` are dropped.
    messages : list of str
        One plain-text sentence per thing dropped (user text quoted by :func:`quote`).

    Examples
    --------
    >>> query, messages = read_query("?alpha=0.85&alpha=0.9&vessel=RIA")
    >>> query
    {'alpha': '0.85', 'vessel': 'RIA'}
    >>> messages
    ["'alpha' is given 2 times; the first value '0.85' is used."]
    """
    import urllib.parse

    text = (search or "")
    text = text[1:] if text.startswith("?") else text
    messages: list[str] = []
    if len(text) > MAX_QUERY_CHARS:
        return {}, [f"The link's query string is too long ({len(text)} characters, at most "
                    f"{MAX_QUERY_CHARS}); it was ignored."]
    fields = [f for f in re.split(r"[&;]", text) if f]
    if len(fields) > MAX_FIELDS:
        messages.append(f"The link has {len(fields)} fields; only the first {MAX_FIELDS} "
                        "were read.")
        fields = fields[:MAX_FIELDS]
    query: dict[str, str] = {}
    counts: dict[str, int] = {}
    for item in fields:
        key, _, value = item.partition("=")
        key = urllib.parse.unquote_plus(key, errors="replace")
        value = urllib.parse.unquote_plus(value, errors="replace")
        counts[key] = counts.get(key, 0) + 1
        if len(value) > MAX_VALUE_CHARS:
            messages.append(f"The value of {quote(key)} is too long ({len(value)} characters, "
                            f"at most {MAX_VALUE_CHARS}); ignored.")
            continue
        query.setdefault(key, value)
    for key, n in counts.items():
        if n > 1 and key in query:
            messages.append(f"{quote(key)} is given {n} times; the first value "
                            f"{quote(query[key])} is used.")
    return query, messages


def _choice(query, key: str, choices, default: str, messages: list[str]) -> str:
    """query[key] if it is one of ``choices``, else ``default`` (or the first choice when
    the default is not one), with a message for an unknown value."""
    chosen = default if default in choices else choices[0]
    raw = query.get(key)
    if raw is None:
        return chosen
    if raw in choices:
        return raw
    messages.append(f"Unknown {key} {quote(raw)} ignored; showing {chosen}.")
    return chosen


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _canonical(value: float) -> str:
    """Shortest text that reads back to the same float, without noise digits."""
    return repr(float(f"{value:.10g}"))


@dataclass(frozen=True)
class ViewState:
    """What a link reproduces: parameters, surrogate, scenario, picked vessel and tree.

    Parameters
    ----------
    params : mapping name -> float
        The eight parameters. [units of ``model.params.PARAMETERS``]
    model : str
        Surrogate preset (``'corrected'`` or ``'reference'``).
    scenario : str
        Key of :data:`SCENARIOS`, or ``'custom'``.
    vessel : str
        Picked proximal vessel.
    tree : str
        Picked structured tree (named by its terminal artery).
    """

    params: Mapping[str, float]
    model: str
    scenario: str = "nominal"
    vessel: str = "MPA"
    tree: str = DEFAULT_TREE

    #: Query keys besides the parameter names.
    KEYS = ("model", "scenario", "vessel", "tree")

    def to_query(self) -> dict[str, str]:
        """Query-string values (strings) of every parameter and selection."""
        out = {name: _canonical(float(self.params[name])) for name in NAMES}
        out.update(model=self.model, scenario=self.scenario, vessel=self.vessel,
                   tree=self.tree)
        return out

    def replace(self, **changes) -> ViewState:
        return replace(self, **changes)

    @classmethod
    def from_query(
        cls,
        query: Mapping[str, str],
        *,
        nominal: Mapping[str, float],
        bounds: Mapping[str, tuple[float, float]],
        models: Sequence[str],
        vessels: Sequence[str],
        trees: Sequence[str],
        default_model: str | None = None,
    ) -> tuple[ViewState, list[str]]:
        """Read a view from query-string values; bad values are clamped or ignored.

        Parameters
        ----------
        query : mapping str -> str
            Raw query values (e.g. ``dict(urllib.parse.parse_qsl(search[1:]))``); keys other
            than the parameter names and :attr:`KEYS` are ignored with a message.
        nominal, bounds : mapping
            Defaults and allowed ranges of the parameters. [parameter units]
        models, vessels, trees : sequence of str
            Allowed surrogate presets (those shipped), vessel names and tree names.
        default_model : str, optional
            Used when the query names none or an unavailable one (default ``models[0]``).

        Returns
        -------
        state : ViewState
        messages : list of str
            One sentence per value that was clamped or ignored (empty when all were fine).
        """
        if not models:
            raise ValueError("no surrogate models are available")
        messages: list[str] = []
        model = default_model if default_model in models else models[0]
        raw_model = query.get("model")
        if raw_model is not None:
            if raw_model in models:
                model = raw_model
            elif raw_model in MODELS:
                messages.append(f"The {raw_model} surrogate is not available yet; showing the "
                                f"{model} surrogate.")
            else:
                messages.append(f"Unknown model {quote(raw_model)} ignored (choose "
                                f"{' or '.join(models)}).")

        params = {k: float(v) for k, v in nominal.items()}
        raw_scenario = query.get("scenario")
        if raw_scenario is not None:
            if raw_scenario in SCENARIOS:
                params = SCENARIOS[raw_scenario].apply(nominal, bounds)
            elif raw_scenario != CUSTOM:
                messages.append(f"Unknown scenario {quote(raw_scenario)} ignored.")

        for name in NAMES:
            if name not in query:
                continue
            text = query[name]
            value = _number(text)
            unit = _unit(name)
            if value is None:
                messages.append(f"{name} = {quote(text)} is not a number; ignored (kept "
                                f"{_short(params[name])}{unit}).")
                continue
            lo, hi = bounds[name]
            if value < lo or value > hi:
                clamped = min(max(value, lo), hi)
                messages.append(f"{name} = {_short(value)}{unit} is outside the surrogate's "
                                f"range [{_short(lo)}, {_short(hi)}]; clamped to "
                                f"{_short(clamped)}.")
                value = clamped
            params[name] = value

        vessel = _choice(query, "vessel", vessels, "MPA", messages)
        tree = _choice(query, "tree", trees, DEFAULT_TREE, messages)

        unknown = sorted(set(query) - set(NAMES) - set(cls.KEYS))
        if unknown:
            shown = ", ".join(quote(k) for k in unknown[:5])
            more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
            messages.append(f"Unknown URL parameter(s) ignored: {shown}{more}.")
        # the scenario shown is the one the parameters equal (explicit values win)
        scenario = match_scenario(params, nominal, bounds)
        return cls(params, model, scenario, vessel, tree), messages


# --------------------------------------------------------------------------- readouts


@dataclass(frozen=True)
class Readout:
    """Clinical summary numbers of one prediction.

    Attributes
    ----------
    systolic, diastolic, mean : float
        MPA pressure at the inlet (proximal location) over the cycle. [mmHg]
    la_mean : float
        Mean pressure at the atrial ends of the four large veins. [mmHg]
    cardiac_output : float
        Mean MPA inflow. [L/min]
    pvr_wood : float
        Pulmonary vascular resistance (mean PA - mean LA) / CO. [Wood units, mmHg min/L]
    pvr_dyn : float
        The same resistance. [dyn s cm^-5]
    cs : float
        Cyclic stretch at the picked vessel and location. [%]
    mean_wss : float
        Cycle-mean wall shear stress at the picked vessel and location. [dyn/cm^2]
    vessel, location : str
        Where ``cs`` and ``mean_wss`` are taken.
    """

    systolic: float
    diastolic: float
    mean: float
    la_mean: float
    cardiac_output: float
    pvr_wood: float
    pvr_dyn: float
    cs: float
    mean_wss: float
    vessel: str
    location: str


def compute_readout(
    outputs: Mapping[str, np.ndarray],
    vessels: Sequence[str],
    la_outlets: Sequence[int],
    vessel: str = "MPA",
    location: str = "mid",
    inflow: str = "MPA",
) -> Readout:
    """Systolic, diastolic and mean PA pressure, CO, PVR, CS and mean WSS.

    Parameters
    ----------
    outputs : mapping
        A prediction or solver record with ``pressure``, ``flow``, ``wss`` (vessel 27,
        location 3, time 128) [mmHg, mL/s, dyn/cm^2] and ``cs`` (27, 3) [%].
    vessels : sequence of str
        Vessel names in the record's order.
    la_outlets : sequence of int
        Indices of the veins whose proximal end is the left atrium.
    vessel, location : str
        Where CS and WSS are read.
    inflow : str
        The main pulmonary artery.

    Returns
    -------
    Readout

    Notes
    -----
    The 128 time samples are equally spaced over one period without repeating the end
    point, so cycle means are plain means. Cardiac output is the mean MPA inflow
    ``Q [mL/s] * 60 / 1000`` [L/min]; ``PVR = (mPAP - mLAP) / CO`` [mmHg min/L = WU] and
    1 WU = 79.99 dyn s cm^-5 (with 1 mmHg = 1333.22 dyn/cm^2).
    """
    names = list(vessels)
    mpa = names.index(inflow)
    k = names.index(vessel)
    loc = LOCATIONS.index(location)
    p_in = np.asarray(outputs["pressure"][mpa, 0], dtype=np.float64)
    q_in = np.asarray(outputs["flow"][mpa, 0], dtype=np.float64)
    p_la = np.asarray(outputs["pressure"][np.asarray(la_outlets), 0], dtype=np.float64)
    mean = float(p_in.mean())
    la_mean = float(p_la.mean())
    co = float(q_in.mean()) * _L_MIN_PER_ML_S
    pvr = (mean - la_mean) / co if co > 0 else float("nan")
    return Readout(
        systolic=float(p_in.max()), diastolic=float(p_in.min()), mean=mean, la_mean=la_mean,
        cardiac_output=co, pvr_wood=pvr, pvr_dyn=pvr * dyn_s_cm5_per_wood(),
        cs=float(outputs["cs"][k, loc]),
        mean_wss=float(np.mean(outputs["wss"][k, loc], dtype=np.float64)),
        vessel=vessel, location=location)


@dataclass(frozen=True)
class ReadoutError:
    """Half-widths of the surrogate's 90 % error band on the readout numbers.

    ``systolic`` / ``diastolic`` are the bands at the times of the maximum and minimum of the
    MPA inlet pressure; cycle means (``mean``, ``la_mean``, ``mean_wss``) take the mean
    half-width over the cycle (the errors of neighbouring times move together, so this is the
    conservative choice); ``pvr_wood`` is ``(mean + la_mean) / CO`` (the inflow is
    prescribed, so cardiac output carries no surrogate error). [units of :class:`Readout`]
    """

    systolic: float
    diastolic: float
    mean: float
    la_mean: float
    pvr_wood: float
    cs: float
    mean_wss: float


def compute_readout_error(
    outputs: Mapping[str, np.ndarray],
    errors: Mapping[str, np.ndarray],
    vessels: Sequence[str],
    la_outlets: Sequence[int],
    vessel: str = "MPA",
    location: str = "mid",
    inflow: str = "MPA",
) -> ReadoutError:
    """The 90 % half-widths of :func:`compute_readout`'s numbers (see :class:`ReadoutError`).

    ``errors`` holds the half-widths of each output (``Prediction.error``).
    """
    names = list(vessels)
    mpa = names.index(inflow)
    k = names.index(vessel)
    loc = LOCATIONS.index(location)
    p_in = np.asarray(outputs["pressure"][mpa, 0], dtype=np.float64)
    e_in = np.asarray(errors["pressure"][mpa, 0], dtype=np.float64)
    e_la = np.asarray(errors["pressure"][np.asarray(la_outlets), 0], dtype=np.float64)
    co = float(np.mean(outputs["flow"][mpa, 0], dtype=np.float64)) * _L_MIN_PER_ML_S
    mean, la = float(e_in.mean()), float(e_la.mean())
    return ReadoutError(
        systolic=float(e_in[int(np.argmax(p_in))]), diastolic=float(e_in[int(np.argmin(p_in))]),
        mean=mean, la_mean=la, pvr_wood=(mean + la) / co if co > 0 else float("nan"),
        cs=float(errors["cs"][k, loc]),
        mean_wss=float(np.mean(errors["wss"][k, loc], dtype=np.float64)))


def band_coverage(pred: Mapping[str, np.ndarray], errors: Mapping[str, np.ndarray],
                  record: Mapping[str, np.ndarray],
                  groups: Sequence[str] = ("pressure", "flow", "wss")) -> dict[str, float]:
    """Share of each group's outputs where the solver lies inside the surrogate's 90 % band,
    and ``'all'`` over the groups together."""
    inside, count = {}, {}
    for g in groups:
        hit = np.abs(np.asarray(pred[g], dtype=np.float64)
                     - np.asarray(record[g], dtype=np.float64)) <= np.asarray(errors[g])
        inside[g], count[g] = float(hit.mean()), hit.size
    total = sum(inside[g] * count[g] for g in groups) / max(sum(count.values()), 1)
    return {**inside, "all": total}


#: Output groups in the accuracy table, with plain names.
GROUP_LABELS: dict[str, str] = {
    "pressure": "pressure", "flow": "flow", "wss": "wall shear stress", "cs": "cyclic stretch",
    "fcw": "forward compression waves", "fdw": "forward decompression waves",
    "bcw": "backward compression waves", "bdw": "backward decompression waves",
    "distal_pressure": "distal pressure", "distal_flow": "distal flow",
    "distal_wss": "distal WSS", "distal_cs": "distal CS",
}


def accuracy_html(metadata: Mapping) -> str:
    """The held-out accuracy of a surrogate (``metadata['test']``) as an HTML table.

    Built only from numbers and the fixed labels above (no user text).
    """
    test = metadata.get("test")
    if not test:
        return ("<div class='note'>This surrogate carries no held-out test report (the "
                "paper's OLS surrogates report their 100-run validation error instead).</div>")
    rows = []
    for g, m in test["groups"].items():
        cover = m.get("coverage90")
        rows.append(f"<tr><td>{GROUP_LABELS.get(g, g)}</td><td>{m['a']:.3f}</td>"
                    f"<td>{100 * m['b']:.1f} %</td><td>{100 * m['worst_point_b']:.1f} %</td>"
                    f"<td>{'' if cover is None else f'{100 * cover:.0f} %'}</td></tr>")
    mpap = test.get("mpap", {})
    head = (f"<div class='note'>Measured on {test['n_test']} solver runs at random prior "
            "points used neither for fitting nor for choosing the model. (a) = sqrt(1 - R²), "
            "(b) = RMS error / RMS value, worst run = (b) of the worst run; band = share of "
            "outputs inside the stated 90 % error band.")
    if mpap:
        head += (f" Mean PA pressure: worst error {100 * mpap['worst_relative']:.1f} %, within "
                 f"5 % at {100 * mpap['within_5_percent']:.0f} % of the runs.")
    head += "</div>"
    return (head + "<table class='acc'><tr><th>output</th><th>(a)</th><th>(b)</th>"
            "<th>worst run</th><th>band</th></tr>" + "".join(rows) + "</table>")


# --------------------------------------------------------------------------- errors


@dataclass(frozen=True)
class ErrorSummary:
    """Surrogate vs solver error of one quantity over all vessels, locations and times.

    Attributes
    ----------
    rms : float
        Root-mean-square difference. [quantity unit]
    relative : float
        ``rms`` over the RMS of the solver values. [%]
    max_abs : float
        Largest absolute difference. [quantity unit]
    unit : str
    """

    rms: float
    relative: float
    max_abs: float
    unit: str


#: Quantities compared by the Verify button: name -> (label, unit).
ERROR_QUANTITIES: dict[str, tuple[str, str]] = {q: QUANTITIES[q]
                                                 for q in ("pressure", "flow", "wss")}


def rms_errors(prediction: Mapping[str, np.ndarray], record: Mapping[str, np.ndarray],
               quantities: Sequence[str] = tuple(ERROR_QUANTITIES)) -> dict[str, ErrorSummary]:
    """RMS error of the surrogate against the full solver, per quantity.

    Parameters
    ----------
    prediction, record : mapping
        Surrogate prediction and solver record (same groups and shapes).
    quantities : sequence of str
        Groups to compare.

    Returns
    -------
    dict name -> ErrorSummary
        ``rms = sqrt(mean((pred - rec)^2))`` over every entry of the group, and
        ``relative = 100 * rms / sqrt(mean(rec^2))``. [unit, %]
    """
    out = {}
    for name in quantities:
        p = np.asarray(prediction[name], dtype=np.float64)
        r = np.asarray(record[name], dtype=np.float64)
        if p.shape != r.shape:
            raise ValueError(f"{name}: prediction shape {p.shape} != record shape {r.shape}")
        diff = p - r
        rms = float(np.sqrt(np.mean(diff * diff)))
        scale = float(np.sqrt(np.mean(r * r)))
        unit = ERROR_QUANTITIES.get(name, (name, ""))[1]
        out[name] = ErrorSummary(rms, 100.0 * rms / scale if scale > 0 else float("nan"),
                                 float(np.max(np.abs(diff))), unit)
    return out


def format_errors(errors: Mapping[str, ErrorSummary]) -> str:
    """One line per quantity: ``'pressure RMS error 0.81 mmHg (2.1 %)'``."""
    lines = []
    for name, e in errors.items():
        label = ERROR_QUANTITIES.get(name, (name, ""))[0]
        unit = UNIT_DISPLAY.get(e.unit, e.unit)
        lines.append(f"{label} RMS error {e.rms:.3g} {unit} ({e.relative:.2g} %)")
    return "; ".join(lines)


# --------------------------------------------------------------------------- network


def vessel_trees(names: Sequence[str], parent: Sequence[int], paired_vein: Sequence[int]
                 ) -> dict[str, list[str]]:
    """The structured trees (terminal-artery names) each vessel feeds or drains.

    Parameters
    ----------
    names : sequence of str
        Vessel names.
    parent : sequence of int
        Parent index per vessel (-1 at the MPA inlet and the atrial ends).
    paired_vein : sequence of int
        For terminal arteries the vein joined through their tree, else -1.

    Returns
    -------
    dict vessel -> list of tree names
        Arteries: the trees downstream; veins: the trees upstream (draining into them).
    """
    out: dict[str, list[str]] = {n: [] for n in names}
    for artery, vein in enumerate(paired_vein):
        if vein < 0:
            continue
        for start in (artery, int(vein)):
            v = start
            while v >= 0:
                out[names[v]].append(names[artery])
                v = int(parent[v])
    return out


# --------------------------------------------------------------------------- export


def prediction_csv(outputs: Mapping[str, np.ndarray], layout: Mapping[str, Mapping],
                   header: Mapping[str, object] | None = None) -> str:
    """Every output of a prediction as a tidy CSV text (one value per row).

    Parameters
    ----------
    outputs : mapping group -> ndarray
        A prediction (or record); shapes as in ``layout``.
    layout : mapping
        ``Surrogate.layout``: per group ``dims``, ``coords`` and ``unit``.
    header : mapping, optional
        Written first as ``# key: value`` lines (read back with ``comment='#'``).

    Returns
    -------
    str
        Columns ``quantity, unit, vessel, location, tree, side, pathway, axis, coordinate,
        value``; ``axis`` names the coordinate (``time_s``, ``interval_start_s``, ``xi``
        the normalised position along a pathway, or empty for the cyclic stretch).
    """
    import pandas as pd

    frames = []
    axis_names = {"time": "time_s", "interval": "interval_start_s", "point": "xi"}
    for group, values in outputs.items():
        spec = layout[group]
        dims = list(spec["dims"])
        arr = np.asarray(values)
        coords = spec.get("coords", {})
        grids = np.meshgrid(*[np.arange(n) for n in arr.shape], indexing="ij")
        cols: dict[str, object] = {"quantity": group, "unit": spec.get("unit", "")}
        for col in ("vessel", "location", "tree", "side", "pathway"):
            if col in dims:
                labels = np.asarray(coords[col], dtype=object)
                cols[col] = labels[grids[dims.index(col)].ravel()]
            else:
                cols[col] = ""
        last = dims[-1]
        if last in axis_names:
            cols["axis"] = axis_names[last]
            cols["coordinate"] = np.asarray(coords[last], dtype=np.float64)[
                grids[-1].ravel()]
        else:
            cols["axis"] = ""
            cols["coordinate"] = np.nan
        cols["value"] = arr.ravel().astype(np.float64)
        frames.append(pd.DataFrame(cols))
    table = pd.concat(frames, ignore_index=True)
    text = io.StringIO()
    for key, value in (header or {}).items():
        text.write(f"# {key}: {value}\n")
    table.to_csv(text, index=False, float_format="%.7g")
    return text.getvalue()
