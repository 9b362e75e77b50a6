"""Names and display labels shared by the solver, the records, the figures and the app.

One home for each: the recorded locations along a vessel, the quantities with their units,
the four wave types with their names and colours, the representative structured tree.
Everything here is data (no imports beyond the standard library), so that any layer can use
it without import cycles.

Examples
--------
>>> LOCATIONS
('proximal', 'mid', 'distal')
>>> display_unit("dyn/cm^2"), display_unit("-")
('dyn/cm²', '')
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_TREE", "LOCATIONS", "PARAMETER_LABELS", "QUANTITIES", "UNIT_DISPLAY",
    "WAVE_COLOURS", "WAVE_NAMES", "display_unit",
]

#: Locations recorded along each proximal vessel: x = 0 (the heart-side end), node N//2 and
#: x = L. The second axis of :class:`model.solver.Solution`'s arrays.
LOCATIONS: tuple[str, ...] = ("proximal", "mid", "distal")

#: Quantities of the proximal records: name -> (label, unit as recorded).
QUANTITIES: dict[str, tuple[str, str]] = {
    "pressure": ("pressure", "mmHg"),
    "flow": ("flow", "mL/s"),
    "wss": ("WSS", "dyn/cm^2"),
    "cs": ("cyclic stretch", "%"),
}

#: Units as shown on a page or a figure (anything not listed is shown as written).
UNIT_DISPLAY: dict[str, str] = {"dyn/cm^2": "dyn/cm²", "W/m^2": "W/m²", "-": ""}

#: The four wave types of the wave-intensity analysis (forward/backward compression and
#: decompression waves) and their display names.
WAVE_NAMES: dict[str, str] = {"fcw": "FCW", "fdw": "FDW", "bcw": "BCW", "bdw": "BDW"}

#: Wave-type colours in every figure and in the dashboard (the paper's Fig. 5: FCW red,
#: FEW cyan, BCW blue, BEW magenta).
WAVE_COLOURS: dict[str, str] = {"fcw": "#D62728", "fdw": "#17BECF", "bcw": "#1F4FD6",
                                "bdw": "#C71EC7"}

#: Parameter names as shown on a page (Unicode, the paper's notation).
PARAMETER_LABELS: dict[str, str] = {
    "K_A": "K_A", "K_ST": "K_ST", "K_V": "K_V", "alpha": "α", "beta": "β",
    "lrr_A": "ℓrr,A", "lrr_V": "ℓrr,V", "r_min": "r_min",
}

#: The paper's representative structured tree (Fig. 8: RIA-D1 with RIV-D1).
DEFAULT_TREE = "RIA_D1"


def display_unit(unit: str) -> str:
    """A unit as shown to a reader ("dyn/cm^2" -> "dyn/cm²", "-" -> "")."""
    return UNIT_DISPLAY.get(unit, unit)
