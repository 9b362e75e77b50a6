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

import functools
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from model.boundary import BOUNDARY_NAMES, BOUNDARY_SPECS
from model.labels import DEFAULT_TREE, LOCATIONS, QUANTITIES, UNIT_DISPLAY
from model.params import SPECS
from model.units import DYN_PER_MMHG

__all__ = [
    "BOUNDARY_LABELS",
    "CUSTOM",
    "PH_THRESHOLDS",
    "PLAIN_NAMES",
    "DEFAULT_TREE",
    "ERROR_QUANTITIES",
    "UNIT_DISPLAY",
    "LOCATIONS",
    "MODELS",
    "MODEL_LABELS",
    "SCENARIOS",
    "SENSITIVITY_QUANTITIES",
    "ErrorSummary",
    "Readout",
    "ReadoutError",
    "Scenario",
    "ViewState",
    "band_coverage",
    "boundary_nominal",
    "classify_ph",
    "check_claims",
    "csv_filename",
    "readout_rows",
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
    "solver_preset",
    "vessel_trees",
]

#: Surrogate presets the dashboard knows, in the order offered: the eight-input surrogates
#: of the two solver presets and their ten-input ones (cardiac output and mean left-atrial
#: pressure as inputs too, ``model.uq.accurate.shipped_name``).
MODELS: tuple[str, ...] = ("corrected", "boundary-corrected", "reference", "boundary-reference")

#: Button labels of the surrogates.
MODEL_LABELS: dict[str, str] = {
    "corrected": "Corrected", "boundary-corrected": "Corrected + CO/wedge",
    "reference": "Reference", "boundary-reference": "Reference + CO/wedge"}


def solver_preset(model: str) -> str:
    """The solver preset behind a surrogate (``boundary-corrected`` -> ``corrected``)."""
    return model.removeprefix("boundary-")

#: Quantities offered for the Sobol' bars: name -> (label, unit) (``model.labels``).
SENSITIVITY_QUANTITIES: dict[str, tuple[str, str]] = dict(QUANTITIES)

#: Plain-language names of the inputs, shown beside their symbols.
PLAIN_NAMES: dict[str, str] = {
    "K_A": "Large-artery stiffness",
    "K_ST": "Small-vessel (tree) stiffness",
    "K_V": "Large-vein stiffness",
    "alpha": "Radius ratio, larger daughter",
    "beta": "Radius ratio, smaller daughter",
    "lrr_A": "Length/radius of small arteries",
    "lrr_V": "Length/radius of small veins",
    "r_min": "Smallest vessel radius",
    "cardiac_output": "Blood pumped per minute",
    "la_mean_pressure": "Pressure the lungs drain into",
}

#: Most scenarios pinned at once for comparison.
MAX_PINS = 3


#: mL/s -> L/min.
_L_MIN_PER_ML_S = 60.0 / 1000.0


def dyn_s_cm5_per_wood() -> float:
    """dyn s cm^-5 in one Wood unit (mmHg min/L): 1333.22 * 60 / 1000 = 79.99."""
    return DYN_PER_MMHG / (1000.0 / 60.0)


# --------------------------------------------------------------------------- boundary inputs


#: Slider labels of the two boundary inputs (issue 14): plain names and units.
BOUNDARY_LABELS: dict[str, str] = {
    "cardiac_output": "Cardiac output [L/min]",
    "la_mean_pressure": "Left-atrial (wedge) pressure [mmHg]",
}


@functools.lru_cache(maxsize=1)
def boundary_nominal() -> dict[str, float]:
    """The boundary inputs of the shipped waveforms: the values every 8-input surrogate and
    every solver run without boundary inputs assume (about 6.86 L/min and 5.89 mmHg).

    Returns
    -------
    dict
        ``cardiac_output`` (the period mean of the MPA inflow) [L/min] and
        ``la_mean_pressure`` (the period mean of the left-atrial waveform) [mmHg].
    """
    from model.boundary import nominal_boundary

    return nominal_boundary()


def boundary_bounds() -> dict[str, tuple[float, float]]:
    """Priors of the boundary inputs (:data:`model.boundary.BOUNDARY_SPECS`). [L/min, mmHg]"""
    return {k: (s.lower, s.upper) for k, s in BOUNDARY_SPECS.items()}


# --------------------------------------------------------------------------- PH definitions


#: Haemodynamic thresholds of pulmonary hypertension at rest and on exercise (Humbert et al.,
#: "2022 ESC/ERS Guidelines for the diagnosis and treatment of pulmonary hypertension", Eur
#: Heart J 43 (2022) 3618-3731, doi:10.1093/eurheartj/ehac237, Table 5).
PH_THRESHOLDS: dict[str, float] = {
    "mpap": 20.0,        # PH: mean PA pressure > 20 mmHg [mmHg]
    "pawp": 15.0,        # post-capillary: wedge pressure > 15 mmHg [mmHg]
    "pvr": 2.0,          # pre-capillary component: PVR > 2 WU [WU]
    "exercise_slope": 3.0,  # exercise PH: mPAP/CO slope > 3 mmHg min/L [mmHg min/L]
}

#: Where :data:`PH_THRESHOLDS` come from, as shown on the page.
PH_SOURCE = ("2022 ESC/ERS guidelines (Humbert et al., Eur Heart J 2022): PH if mean PAP "
             "> 20 mmHg; pre-capillary if wedge ≤ 15 mmHg and PVR > 2 WU; post-capillary if "
             "wedge > 15 mmHg (combined if PVR > 2 WU as well).")


def classify_ph(mpap: float, pawp: float, pvr: float) -> str:
    """The haemodynamic class of the 2022 ESC/ERS guidelines (:data:`PH_THRESHOLDS`).

    Parameters
    ----------
    mpap : float
        Mean pulmonary arterial pressure. [mmHg]
    pawp : float
        Pulmonary arterial wedge (mean left-atrial) pressure. [mmHg]
    pvr : float
        Pulmonary vascular resistance. [WU]

    Returns
    -------
    str
        ``'no PH'``, ``'pre-capillary PH'``, ``'isolated post-capillary PH'``, ``'combined
        post- and pre-capillary PH'`` or ``'unclassified PH'`` (mPAP > 20 with a normal
        wedge pressure and PVR).

    Examples
    --------
    >>> classify_ph(17.0, 5.9, 1.6), classify_ph(41.0, 5.9, 5.1)
    ('no PH', 'pre-capillary PH')
    >>> classify_ph(31.0, 20.0, 1.6), classify_ph(55.0, 20.0, 5.1)
    ('isolated post-capillary PH', 'combined post- and pre-capillary PH')
    """
    t = PH_THRESHOLDS
    if not mpap > t["mpap"]:
        return "no PH"
    if pawp > t["pawp"]:
        return ("combined post- and pre-capillary PH" if pvr > t["pvr"]
                else "isolated post-capillary PH")
    return "pre-capillary PH" if pvr > t["pvr"] else "unclassified PH"


# --------------------------------------------------------------------------- scenarios


@dataclass(frozen=True)
class Claim:
    """One checkable statement of a scenario's text about the values shown.

    ``quantity`` is a key of :func:`scenario_values` (``mpap``, ``pvr``, ``co``, ``lap``,
    ``pulse``, ``class``, ``d_mpap``, ``d_pvr``, ``d_pulse``, ``slope``, ...: ``d_`` is the
    change from the nominal scenario); ``op`` one of ``'<', '<=', '>', '>=', '=='`` and
    ``'abs<'`` (absolute value below); ``value`` the number or class it is compared with.
    """

    quantity: str
    op: str
    value: float | str

    def holds(self, values: Mapping[str, float | str]) -> bool:
        x = values[self.quantity]
        if self.op == "==":
            return x == self.value
        x, v = float(x), float(self.value)  # type: ignore[arg-type]
        return {"<": x < v, "<=": x <= v, ">": x > v, ">=": x >= v,
                "abs<": abs(x) < v}[self.op]

    def __str__(self) -> str:
        return f"{self.quantity} {self.op} {self.value}"


@dataclass(frozen=True)
class Scenario:
    """A named point of the parameters and boundary inputs for teaching.

    Parameters
    ----------
    label : str
        Name shown in the selector.
    description : str
        One or two sentences: what is changed and what to look for.
    values : mapping name -> float
        Inputs that differ from the nominal point. [units of ``model.params`` and
        ``model.boundary``]
    claims : tuple of Claim
        What the description says about the values shown, checked by a test against the
        shipped surrogates (``tests/app/test_dashboard.py``).
    """

    label: str
    description: str
    values: Mapping[str, float] = field(default_factory=dict)
    claims: tuple[Claim, ...] = ()

    @property
    def needs_boundary(self) -> bool:
        """Whether the scenario moves a boundary input (needs a ten-input surrogate)."""
        return any(k in BOUNDARY_SPECS for k in self.values)

    def apply(self, nominal: Mapping[str, float],
              bounds: Mapping[str, tuple[float, float]]) -> dict[str, float]:
        """The full point: nominal values overridden (those in ``nominal``), clipped to
        ``bounds``."""
        point = {k: float(v) for k, v in nominal.items()}
        for name, value in self.values.items():
            if name not in point:
                continue
            lo, hi = bounds[name]
            point[name] = min(max(float(value), lo), hi)
        return point


def _c(quantity: str, op: str, value: float | str) -> Claim:
    return Claim(quantity, op, value)


#: Teaching scenarios. Values stay inside the priors (the surrogates' range), near the bounds
#: so that the effect is visible. The texts state only what :attr:`Scenario.claims` check.
SCENARIOS: dict[str, Scenario] = {
    "nominal": Scenario(
        "Nominal",
        "The paper's nominal parameters (Table 2) with the measured inflow and left-atrial "
        "pressure: a normotensive adult lung. Mean PA pressure stays below the 20 mmHg "
        "threshold of pulmonary hypertension and PVR below 2 WU.",
        {}, (_c("class", "==", "no PH"), _c("mpap", "<=", 20.0), _c("pvr", "<=", 2.0))),
    "rarefaction": Scenario(
        "Microvascular rarefaction",
        "Lower radius scaling factors alpha and beta narrow every daughter vessel of the "
        "structured trees, so fewer, smaller microvessels carry the flow: PVR and mean PA "
        "pressure rise well above their thresholds while the wedge pressure stays normal, "
        "as in pre-capillary pulmonary hypertension.",
        {"alpha": 0.81, "beta": 0.61},
        (_c("class", "==", "pre-capillary PH"), _c("d_mpap", ">", 10.0),
         _c("d_pvr", ">", 1.0))),
    "distal_remodelling": Scenario(
        "Distal remodelling",
        "A larger minimum radius r_min ends the structured trees at bigger vessels, as if the "
        "smallest arterioles and venules were lost: watch the distal profiles. The mean PA "
        "pressure moves by less than 2 mmHg: the smallest vessels of the trees carry little "
        "of the resistance in this model.",
        {"r_min": 0.0098}, (_c("d_mpap", "abs<", 2.0),)),
    "stiff_arteries": Scenario(
        "Stiffened proximal arteries",
        "A high K_A stiffens the 15 large arteries. Within the prior's range the MPA pressure "
        "hardly changes (mean by less than 1 mmHg, pulse pressure by less than 2 mmHg): in "
        "this model the large arteries' stiffness does not set the pressure, the "
        "microvasculature does (compare microvascular rarefaction).",
        {"K_A": 1.0e6}, (_c("d_mpap", "abs<", 1.0), _c("d_pulse", "abs<", 2.0))),
    "stiff_veins": Scenario(
        "Stiffened proximal veins",
        "A high K_V stiffens the 12 large veins, as in venous injury after left heart failure: "
        "venous pulsatility changes (pick a vein) while the mean PA pressure moves by less "
        "than 1 mmHg.",
        {"K_V": 1.08e6}, (_c("d_mpap", "abs<", 1.0),)),
    "stiff_microvessels": Scenario(
        "Stiffened microvessels",
        "A high K_ST stiffens every structured-tree vessel, arterial and venous: the trees "
        "store less blood with each beat, so the pulse pressure in the MPA rises (compare the "
        "systolic and diastolic pressures with the nominal scenario's) while the mean PA "
        "pressure moves by less than 1 mmHg.",
        {"K_ST": 3.2e5}, (_c("d_pulse", ">", 0.0), _c("d_mpap", "abs<", 1.0))),
    "exercise": Scenario(
        "Exercise (raised cardiac output)",
        "Cardiac output raised to 8.5 L/min, the top of the prior (mild exercise). Mean PA "
        "pressure rises with the flow, by less than the 3 mmHg·min/L of exercise pulmonary "
        "hypertension, and PVR stays the same: in this model the small vessels' resistance "
        "does not depend on their pressure (the structured trees are linear), so nothing "
        "recruits or distends them. In a real lung that recruitment lowers PVR during "
        "exercise: one of the model's limitations.",
        {"cardiac_output": 8.5},
        (_c("d_co", ">", 1.0), _c("d_mpap", ">", 0.0), _c("d_pvr", "<", 0.05),
         _c("d_pvr", ">", -0.05), _c("slope", "<", 3.0))),
    "post_capillary": Scenario(
        "Post-capillary PH (left-heart disease)",
        "Left-atrial (wedge) pressure raised to 20 mmHg, as in left-heart disease; the lung "
        "vessels themselves are nominal. The raised wedge pressure backs up into the lung: "
        "mean PA pressure rises above 20 mmHg while PVR stays at or below 2 WU: isolated "
        "post-capillary pulmonary hypertension.",
        {"la_mean_pressure": 20.0},
        (_c("class", "==", "isolated post-capillary PH"), _c("d_mpap", ">", 5.0))),
    "combined": Scenario(
        "Combined pre- and post-capillary PH",
        "Raised wedge pressure (20 mmHg) together with microvascular rarefaction (lower alpha "
        "and beta): mean PA pressure above 20 mmHg, wedge pressure above 15 mmHg and PVR above "
        "2 WU: combined post- and pre-capillary pulmonary hypertension.",
        {"alpha": 0.81, "beta": 0.61, "la_mean_pressure": 20.0},
        (_c("class", "==", "combined post- and pre-capillary PH"), _c("d_mpap", ">", 10.0))),
}

#: Selector value meaning "edited by hand".
CUSTOM = "custom"


def scenarios_for(inputs: Sequence[str]) -> dict[str, Scenario]:
    """The scenarios a surrogate with these inputs can show (the boundary scenarios need
    the two boundary inputs)."""
    names = set(inputs)
    return {k: s for k, s in SCENARIOS.items() if set(s.values) <= names}


def scenario_values(readout: Readout, nominal: Readout,
                    distal_cs: float | None = None, nominal_distal_cs: float | None = None
                    ) -> dict[str, float | str]:
    """The numbers a scenario's claims are about, from the readouts shown.

    ``readout`` is the scenario's, ``nominal`` the nominal scenario's (same surrogate,
    vessel and location); ``distal_cs`` the mean cyclic stretch of the distal profiles.
    """
    out: dict[str, float | str] = {
        "mpap": readout.mean, "pvr": readout.pvr_wood, "co": readout.cardiac_output,
        "lap": readout.la_mean, "pulse": readout.systolic - readout.diastolic,
        "class": classify_ph(readout.mean, readout.la_mean, readout.pvr_wood),
        "d_mpap": readout.mean - nominal.mean, "d_pvr": readout.pvr_wood - nominal.pvr_wood,
        "d_co": readout.cardiac_output - nominal.cardiac_output,
        "d_pulse": (readout.systolic - readout.diastolic)
        - (nominal.systolic - nominal.diastolic),
    }
    dco = readout.cardiac_output - nominal.cardiac_output
    out["slope"] = (readout.mean - nominal.mean) / dco if abs(dco) > 1e-9 else float("nan")
    if distal_cs is not None and nominal_distal_cs is not None:
        out["d_distal_cs"] = distal_cs - nominal_distal_cs
    return out


def check_claims(scenario: Scenario, values: Mapping[str, float | str]) -> list[str]:
    """The claims of ``scenario`` that ``values`` (:func:`scenario_values`) break."""
    return [f"{c} (shown: {values.get(c.quantity)})" for c in scenario.claims
            if c.quantity in values and not c.holds(values)]


def match_scenario(point: Mapping[str, float], nominal: Mapping[str, float],
                   bounds: Mapping[str, tuple[float, float]], rtol: float = 1e-9,
                   scenarios: Mapping[str, Scenario] | None = None) -> str:
    """Key of the scenario that ``point`` equals, or ``'custom'``.

    Only the names in ``nominal`` are compared (a scenario moving an input the surrogate
    does not have never matches, unless ``scenarios`` leaves it out).
    """
    for key, scenario in (SCENARIOS if scenarios is None else scenarios).items():
        if any(k not in nominal for k in scenario.values):
            continue
        target = scenario.apply(nominal, bounds)
        if all(math.isclose(float(point[k]), target[k], rel_tol=rtol, abs_tol=0.0)
               for k in target if k in point):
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
    unit = SPECS[name].unit if name in SPECS else BOUNDARY_SPECS[name].unit
    return "" if unit == "-" else " " + UNIT_DISPLAY.get(unit, unit)


#: Longest query string read (characters after '?'); a longer one is ignored whole. A full
#: view link is about 250 characters.
MAX_QUERY_CHARS = 16384
#: Longest value of one key that is read; longer values are ignored with a notice.
MAX_VALUE_CHARS = 64
#: Longer limits of keys that hold lists (three pins of ten inputs each).
_VALUE_CHARS = {"pins": 720}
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
        if len(value) > _VALUE_CHARS.get(key, MAX_VALUE_CHARS):
            messages.append(f"The value of {quote(key)} is too long ({len(value)} characters, "
                            f"at most {_VALUE_CHARS.get(key, MAX_VALUE_CHARS)}); ignored.")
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
    """Shortest text that reads back to the same float, without noise digits (a value
    that is not round, such as the shipped waveforms' cardiac output, is written in full)."""
    short = float(f"{value:.10g}")
    return repr(short if abs(short - value) <= 1e-12 * abs(value) else float(value))


@dataclass(frozen=True)
class ViewState:
    """What a link reproduces: every choice of the view.

    Parameters
    ----------
    params : mapping name -> float
        The eight parameters and the two boundary inputs. [units of
        ``model.params.PARAMETERS`` and ``model.boundary.BOUNDARY_SPECS``]
    model : str
        Surrogate preset (``'corrected'`` or ``'reference'``).
    scenario : str
        Key of :data:`SCENARIOS`, or ``'custom'``.
    vessel : str
        Picked proximal vessel.
    tree : str
        Picked structured tree (named by its terminal artery).
    location : str
        Location along the vessel (:data:`LOCATIONS`).
    sensitivity : str
        Quantity of the Sobol' bars (:data:`SENSITIVITY_QUANTITIES`).
    pins : tuple of str
        Scenario keys pinned for comparison, in pin order (at most :data:`MAX_PINS`).
    """

    params: Mapping[str, float]
    model: str
    scenario: str = "nominal"
    vessel: str = "MPA"
    tree: str = DEFAULT_TREE
    location: str = "proximal"
    sensitivity: str = "pressure"
    pins: tuple[str, ...] = ()

    #: Query keys besides the parameter and boundary-input names.
    KEYS = ("model", "scenario", "vessel", "tree", "location", "sensitivity", "pins")

    def to_query(self) -> dict[str, str]:
        """Query-string values (strings) of every parameter and selection."""
        out = {name: _canonical(float(value)) for name, value in self.params.items()}
        out.update(model=self.model, scenario=self.scenario, vessel=self.vessel,
                   tree=self.tree, location=self.location, sensitivity=self.sensitivity)
        if self.pins:
            out["pins"] = ",".join(self.pins)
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
        fixed: Sequence[str] = (),
        vessel_trees: Mapping[str, Sequence[str]] | None = None,
        scenarios: Mapping[str, Scenario] | None = None,
    ) -> tuple[ViewState, list[str]]:
        """Read a view from query-string values; bad values are clamped or ignored.

        Parameters
        ----------
        query : mapping str -> str
            Raw query values (:func:`read_query`); keys other than the names in ``nominal``,
            the boundary inputs and :attr:`KEYS` are ignored with a message.
        nominal, bounds : mapping
            Defaults and allowed ranges of the inputs (the eight parameters, and the
            boundary inputs). [input units]
        models, vessels, trees : sequence of str
            Allowed surrogate presets (those shipped), vessel names and tree names.
        default_model : str, optional
            Used when the query names none or an unavailable one (default ``models[0]``).
        fixed : sequence of str
            Inputs of ``nominal`` that this surrogate cannot vary (the boundary inputs of an
            8-input surrogate): a value in the link other than the nominal one is reported
            and ignored.
        vessel_trees : mapping vessel -> trees, optional
            The trees each vessel feeds or drains (:func:`vessel_trees`): a link's tree
            that the vessel does not reach is replaced by the vessel's first tree.
        scenarios : mapping, optional
            The scenarios offered (default all of :data:`SCENARIOS`).

        Returns
        -------
        state : ViewState
        messages : list of str
            One sentence per value that was clamped or ignored (empty when all were fine).
        """
        if not models:
            raise ValueError("no surrogate models are available")
        scenarios = SCENARIOS if scenarios is None else scenarios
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
            if raw_scenario in scenarios:
                params = scenarios[raw_scenario].apply(nominal, bounds)
            elif raw_scenario in SCENARIOS:
                messages.append(f"The scenario {SCENARIOS[raw_scenario].label!r} needs a "
                                "surrogate with the boundary inputs; ignored.")
            elif raw_scenario != CUSTOM:
                messages.append(f"Unknown scenario {quote(raw_scenario)} ignored.")

        for name in nominal:
            if name not in query:
                continue
            text = query[name]
            value = _number(text)
            unit = _unit(name)
            if value is None:
                messages.append(f"{name} = {quote(text)} is not a number; ignored (kept "
                                f"{_short(params[name])}{unit}).")
                continue
            if name in fixed:
                if not math.isclose(value, params[name], rel_tol=1e-6):
                    messages.append(f"{name} = {_short(value)}{unit} cannot be varied with this "
                                    f"surrogate (built with fixed boundary conditions); kept "
                                    f"{_short(params[name])}{unit}.")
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
        reach = list((vessel_trees or {}).get(vessel, ()))
        if reach and tree not in reach:
            if "tree" in query and query["tree"] in trees:
                messages.append(f"The tree {tree} is not fed or drained by {vessel}; showing "
                                f"{reach[0]}.")
            tree = reach[0]
        location = _choice(query, "location", LOCATIONS, "proximal", messages)
        sensitivity = _choice(query, "sensitivity", tuple(SENSITIVITY_QUANTITIES), "pressure",
                              messages)
        pins: list[str] = []
        for key in (query.get("pins") or "").split(","):
            if not key:
                continue
            if pin_point(key, nominal, bounds, scenarios, fixed) is None:
                messages.append(f"Pin {quote(key)} could not be read; ignored.")
            elif key not in pins and len(pins) < MAX_PINS:
                pins.append(key)

        unknown = sorted(set(query) - set(nominal) - set(BOUNDARY_NAMES) - set(cls.KEYS))
        if unknown:
            shown = ", ".join(quote(k) for k in unknown[:5])
            more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
            messages.append(f"Unknown URL parameter(s) ignored: {shown}{more}.")
        # the scenario shown is the one the parameters equal (explicit values win)
        scenario = match_scenario(params, nominal, bounds, scenarios=scenarios)
        return (cls(params, model, scenario, vessel, tree, location, sensitivity,
                    tuple(pins)), messages)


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
    cardiac_output: float | None = None,
    la_mean: float | None = None,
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
    cardiac_output, la_mean : float, optional
        The prescribed cardiac output [L/min] and mean left-atrial pressure [mmHg] (the
        boundary inputs) used instead of the outputs' mean MPA flow and atrial-end pressure:
        for a surrogate prediction they are known exactly, where the outputs carry the
        surrogate's error.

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
    la_mean = float(p_la.mean()) if la_mean is None else float(la_mean)
    co = (float(q_in.mean()) * _L_MIN_PER_ML_S if cardiac_output is None
          else float(cardiac_output))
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
    prescribed, so cardiac output carries no surrogate error; ``la_mean`` is 0 when the
    left-atrial pressure is the prescribed input). [units of :class:`Readout`]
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
    cardiac_output: float | None = None,
    la_exact: bool = False,
) -> ReadoutError:
    """The 90 % half-widths of :func:`compute_readout`'s numbers (see :class:`ReadoutError`).

    ``errors`` holds the half-widths of each output (``Prediction.error``);
    ``cardiac_output`` [L/min] the prescribed one (default the outputs' mean MPA flow);
    ``la_exact``: the left-atrial pressure is the prescribed input (no error).
    """
    names = list(vessels)
    mpa = names.index(inflow)
    k = names.index(vessel)
    loc = LOCATIONS.index(location)
    p_in = np.asarray(outputs["pressure"][mpa, 0], dtype=np.float64)
    e_in = np.asarray(errors["pressure"][mpa, 0], dtype=np.float64)
    e_la = np.asarray(errors["pressure"][np.asarray(la_outlets), 0], dtype=np.float64)
    co = (float(np.mean(outputs["flow"][mpa, 0], dtype=np.float64)) * _L_MIN_PER_ML_S
          if cardiac_output is None else float(cardiac_output))
    mean, la = float(e_in.mean()), (0.0 if la_exact else float(e_la.mean()))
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
    kind = ("Multi-fidelity surrogate (the linear model plus a polynomial chaos of the "
            "solver's departure from it). " if metadata.get("low_fidelity") else "")
    head = (f"<div class='note'>{kind}Measured on {test['n_test']} solver runs at random prior "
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
                   header: Mapping[str, object] | None = None,
                   rows: Sequence[Mapping[str, object]] = ()) -> str:
    """Every output of a prediction as a tidy CSV text (one value per row).

    Parameters
    ----------
    outputs : mapping group -> ndarray
        A prediction (or record); shapes as in ``layout``.
    layout : mapping
        ``Surrogate.layout``: per group ``dims``, ``coords`` and ``unit``.
    header : mapping, optional
        Written first as ``# key: value`` lines (read back with ``comment='#'``).
    rows : sequence of mapping, optional
        Extra rows written first (e.g. :func:`readout_rows`); missing columns are empty.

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
    if rows:
        frames.insert(0, pd.DataFrame([{"quantity": "", "unit": "", "vessel": "",
                                        "location": "", "tree": "", "side": "",
                                        "pathway": "", "axis": "", "coordinate": np.nan,
                                        **r} for r in rows]))
    table = pd.concat(frames, ignore_index=True)
    text = io.StringIO()
    for key, value in (header or {}).items():
        text.write(f"# {key}: {value}\n")
    table.to_csv(text, index=False, float_format="%.7g")
    return text.getvalue()


# --------------------------------------------------------------------------- pins


def pin_key(point: Mapping[str, float], nominal: Mapping[str, float],
            bounds: Mapping[str, tuple[float, float]],
            scenarios: Mapping[str, Scenario] | None = None) -> str:
    """The URL text of a pinned point: its scenario's key, or its inputs that differ from
    the nominal ones as ``name:value;name:value`` (``'nominal'`` when none do).

    Examples
    --------
    >>> from model.params import bounds, nominal
    >>> pin_key(dict(nominal(), alpha=0.81, beta=0.61), nominal(), bounds())
    'rarefaction'
    >>> pin_key(dict(nominal(), K_A=9e5), nominal(), bounds())
    'K_A:900000.0'
    """
    match = match_scenario(point, nominal, bounds, scenarios=scenarios)
    if match != CUSTOM:
        return match
    return ";".join(f"{k}:{_canonical(float(point[k]))}" for k in nominal
                    if k in point and not math.isclose(float(point[k]), float(nominal[k]),
                                                       rel_tol=1e-9))


def pin_point(key: str, nominal: Mapping[str, float],
              bounds: Mapping[str, tuple[float, float]],
              scenarios: Mapping[str, Scenario] | None = None,
              fixed: Sequence[str] = ()) -> dict[str, float] | None:
    """The point of a pin's URL text (:func:`pin_key`), or None if it cannot be read (an
    unknown scenario or name, a value that is not a number or lies outside ``bounds``)."""
    scenarios = SCENARIOS if scenarios is None else scenarios
    if key in scenarios:
        return scenarios[key].apply(nominal, bounds)
    point = {k: float(v) for k, v in nominal.items()}
    for item in key.split(";"):
        name, sep, text = item.partition(":")
        value = _number(text)
        if not sep or name not in point or value is None:
            return None
        lo, hi = bounds[name]
        if not lo <= value <= hi:
            return None
        if name not in fixed:
            point[name] = value
    return point


def pin_label(key: str, scenarios: Mapping[str, Scenario] | None = None) -> str:
    """A short plain-text name of a pin: its scenario's label, else its changed inputs."""
    scenarios = SCENARIOS if scenarios is None else scenarios
    if key in scenarios:
        return scenarios[key].label
    return ", ".join(f"{k} = {_short(_number(v) or 0.0)}" for k, _, v in
                     (item.partition(":") for item in key.split(";")))


# --------------------------------------------------------------------------- guided tour


@dataclass(frozen=True)
class TourStep:
    """One step of the guided tour: a title, what to look at, and the view it sets.

    ``view`` holds :class:`Dashboard` keywords (``scenario``, ``vessel``, ``sensitivity``,
    ...) applied when the step opens; ``pin`` pins the nominal scenario (the healthy lung)
    to compare with; ``needs_boundary`` steps are left out with an 8-input surrogate.
    """

    title: str
    text: str
    view: Mapping[str, str] = field(default_factory=dict)
    pin: bool = False
    needs_boundary: bool = False


#: The teacher's 15 minutes: 7 steps with a ten-input surrogate, 5 with an 8-input one.
TOUR: tuple[TourStep, ...] = (
    TourStep("1. A healthy lung",
             "The nominal scenario. Find the mean PA pressure card: it is below the 20 mmHg "
             "threshold of pulmonary hypertension, and PVR is below 2 WU. The pressure plot "
             "shows one heartbeat at three points along the main pulmonary artery; the faint "
             "band is the range over all parameter values, the darker one the surrogate's "
             "own error.",
             {"scenario": "nominal", "vessel": "MPA", "location": "proximal",
              "sensitivity": "pressure"}),
    TourStep("2. Narrowed small vessels",
             "Microvascular rarefaction: the small vessels of the trees are narrower. The "
             "healthy lung is pinned (grey) for comparison. Mean PA pressure and PVR rise "
             "well above their thresholds while the wedge pressure stays normal: "
             "pre-capillary pulmonary hypertension.",
             {"scenario": "rarefaction"}, pin=True),
    TourStep("3. Stiff large arteries",
             "Stiffening the large arteries changes the pressure very little (compare with "
             "the pinned healthy lung): in this model the resistance sits in the small "
             "vessels, not the large ones.",
             {"scenario": "stiff_arteries"}, pin=True),
    TourStep("4. Which input matters?",
             "The Sobol' bars share out the variation of the MPA pressure over the whole "
             "prior between the inputs: the inputs that shape the small vessels of the trees "
             "(the radius ratios alpha and beta, the smallest radius r_min) carry much of it, "
             "the three stiffnesses almost none.",
             {"scenario": "nominal", "vessel": "MPA", "location": "proximal",
              "sensitivity": "pressure"}),
    TourStep("5. Exercise",
             "Cardiac output raised to 8.5 L/min. Mean PA pressure rises with the flow and PVR "
             "stays the same: this model's small vessels do not distend or recruit, as a real "
             "lung's do during exercise.",
             {"scenario": "exercise"}, pin=True, needs_boundary=True),
    TourStep("6. Left-heart disease",
             "The wedge (left-atrial) pressure is raised to 20 mmHg with healthy lung "
             "vessels: the pressure backs up, mean PA pressure exceeds 20 mmHg but PVR stays "
             "normal: isolated post-capillary pulmonary hypertension.",
             {"scenario": "post_capillary"}, pin=True, needs_boundary=True),
    TourStep("7. Both at once",
             "Raised wedge pressure and narrowed small vessels: combined post- and "
             "pre-capillary pulmonary hypertension. Now check one prediction: press 'Verify "
             "with the full solver' to run the real model (about a second).",
             {"scenario": "combined"}, pin=True, needs_boundary=True),
    TourStep("5. Check with the full solver",
             "The surrogate is a fast stand-in for the 1D model. Press 'Verify with the full "
             "solver': the real model runs for the current parameters and its curves appear "
             "black and dashed, with the error of the surrogate.",
             {"scenario": "rarefaction"}),
)


def tour_steps(boundary: bool) -> list[TourStep]:
    """The tour for a surrogate with (``boundary``) or without the boundary inputs."""
    if boundary:
        return [s for s in TOUR if not s.title.startswith("5. Check")]
    return [s for s in TOUR if not s.needs_boundary]


# --------------------------------------------------------------------------- export names


def readout_rows(readout: Readout) -> list[dict[str, object]]:
    """The readout numbers as rows of :func:`prediction_csv` (``axis`` = ``'readout'``)."""
    where = {"vessel": readout.vessel, "location": readout.location}
    rows = [("systolic_pa_pressure", "mmHg", readout.systolic, {}),
            ("diastolic_pa_pressure", "mmHg", readout.diastolic, {}),
            ("mean_pa_pressure", "mmHg", readout.mean, {}),
            ("wedge_pressure", "mmHg", readout.la_mean, {}),
            ("cardiac_output", "L/min", readout.cardiac_output, {}),
            ("pvr", "WU", readout.pvr_wood, {}),
            ("pvr_dyn", "dyn s cm^-5", readout.pvr_dyn, {}),
            ("cyclic_stretch", "%", readout.cs, where),
            ("mean_wss", "dyn/cm^2", readout.mean_wss, where)]
    return [{"quantity": q, "unit": u, "axis": "readout", "value": float(v), **w}
            for q, u, v, w in rows]


def csv_filename(model: str, scenario: str, point: Mapping[str, float],
                 nominal: Mapping[str, float]) -> str:
    """A file name naming the surrogate, the scenario and the inputs that differ from the
    nominal ones (only fixed names and numbers: safe on every file system).

    Examples
    --------
    >>> csv_filename("corrected", "rarefaction", {"alpha": 0.81}, {"alpha": 0.83})
    'pulmo_corrected_rarefaction_alpha-0.81.csv'
    >>> csv_filename("reference", "nominal", {"alpha": 0.83}, {"alpha": 0.83})
    'pulmo_reference_nominal.csv'
    """
    changed = [f"{k}-{_short(float(point[k]))}" for k in nominal
               if k in point and not math.isclose(float(point[k]), float(nominal[k]),
                                                  rel_tol=1e-9)]
    name = "_".join(["pulmo", model, scenario, *changed])
    return re.sub(r"[^A-Za-z0-9_.+-]", "", name) + ".csv"
