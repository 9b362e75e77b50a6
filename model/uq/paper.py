"""The paper's published numbers next to ours (the comparison table of the study).

Colebank & Chesler (2024) quote ranges in their Results text; :func:`comparison_rows` puts
each beside the same quantity computed from a surrogate.

References
----------
M. J. Colebank, N. C. Chesler, "Efficient uncertainty quantification in a multiscale model
of pulmonary arterial and venous hemodynamics", Biomech. Model. Mechanobiol. (2024).
doi:10.1007/s10237-024-01875-x
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..labels import PARAMETER_LABELS
from .analysis import _coords, _network, _vessel_sets, proximal_index_summary

__all__ = ["comparison_rows"]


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
