"""Fix-by-fix attribution: what the ``corrected`` preset's fixes change, one at a time.

The two presets differ in the settings of :mod:`model.settings`; :data:`FIXES` groups them
into the fixes they implement (settings that belong to one quirk travel together: the two
left-atrial switches of Q2, the two viscosity constants of Q7, and the four start-up and
periodicity switches). :func:`variants` lists the runs of an attribution: the two presets,
every fix switched on alone in ``reference`` (``+fix``) and off alone in ``corrected``
(``-fix``). :func:`headline` reduces a record to the outputs the table reports and
:func:`report_tables` writes the table (``scripts/attribution.py`` runs the solves).

Pure numpy; nothing here solves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..settings import preset

__all__ = ["FIXES", "HEADLINE", "effects", "headline", "report_tables", "slim", "variants"]

#: fix -> (its corrected settings, whether it only changes post-processing). The reference
#: values are those of ``preset('reference')``.
FIXES: dict[str, tuple[dict[str, Any], bool]] = {
    "Q1 tree frequencies": ({"tree_omega": "physical"}, False),
    "Q2 left-atrial area law": ({"la_area_law": "consistent", "la_half_step": "average"},
                                False),
    "Q3 ghost-point flux factor": ({"ghost_flux_factor": 1.1}, False),
    "Q4 exact vessel lengths": ({"grid": "exact_length"}, False),
    "Q6 Table-1 geometry": ({"geometry": "paper"}, False),
    "Q7 Pries viscosity": ({"viscosity_exp_coeff": 0.085, "viscosity_constants": "float64"},
                           False),
    "Q8 Bessel Womersley": ({"womersley": "bessel"}, False),
    "Q9 first-period memory": ({"first_period_memory": True}, False),
    "characteristic matching": ({"matching": "characteristic"}, False),
    "start and periodicity": ({"initial_state": "periodic", "convergence_tol_mmhg2": 0.05,
                               "period_extrapolation": True, "output_extra_period": False},
                              False),
    "Q19 tree stiffness (post)": ({"micro_tree_K": "K_ST"}, True),
    "Q22 WIA venous stiffness (post)": ({"wia_vein_K": "K_V"}, True),
}

#: The headline outputs, their unit and how a run's record is reduced to them.
HEADLINE = {
    "mpa_sys": "mmHg", "mpa_dia": "mmHg", "mpa_mean": "mmHg",
    "cs_art": "%", "cs_ven": "%", "wss_cap_alpha": "dyn/cm²", "wss_cap_beta": "dyn/cm²",
    "bew_liv": "kW/m²",
}

_MID = 1  # location index of the proximal quantities (settings.qoi_location = 'mid')


def _check_fixes() -> None:
    ref, cor = preset("reference").as_dict(), preset("corrected").as_dict()
    covered = {k for settings, _ in FIXES.values() for k in settings}
    differ = {k for k in ref if ref[k] != cor[k]}
    if covered != differ:
        raise AssertionError(f"FIXES cover {sorted(covered)}, the presets differ in "
                             f"{sorted(differ)}")
    for settings, _ in FIXES.values():
        for k, v in settings.items():
            if cor[k] != v:
                raise AssertionError(f"FIXES: {k} = {v!r}, corrected has {cor[k]!r}")


_check_fixes()


def variants() -> list[tuple[str, Any, str | None]]:
    """The runs of one attribution point: ``(name, settings, solve_as)``.

    ``solve_as`` is None for a run that needs its own solve, or the name of the run whose
    solution it reuses (post-processing fixes: only the record differs). Names: 'reference',
    'corrected', '+FIX' (on alone in reference) and '-FIX' (off alone in corrected); the
    solving runs come first.
    """
    ref, cor = preset("reference"), preset("corrected")
    solving: list[tuple[str, Any, str | None]] = [("reference", ref, None),
                                                  ("corrected", cor, None)]
    post: list[tuple[str, Any, str | None]] = []
    for fix, (settings, post_only) in FIXES.items():
        off = {k: getattr(ref, k) for k in settings}
        on_run = (f"+{fix}", ref.replace(**settings), "reference" if post_only else None)
        off_run = (f"-{fix}", cor.replace(**off), "corrected" if post_only else None)
        (post if post_only else solving).extend([on_run, off_run])
    return solving + post


def headline(record: Mapping[str, np.ndarray] | None, network=None) -> dict[str, np.ndarray]:
    """The outputs an attribution keeps of one record (NaN for a failed run).

    ``p_mpa`` (128,) MPA pressure over the cycle [mmHg], ``cs`` (27,) proximal CS [%],
    ``dwss_cap`` (8, 2) arterial WSS at the capillary end, alpha and beta pathway
    [dyn/cm^2], ``dp_root`` (8, 2) arterial pressure at the tree root [mmHg], ``dcs``
    (8, 2, 2, 50) the distal CS profiles [%], ``q_la`` (4,) mean flow of the four large veins
    [mL/s], ``wia_la`` (4, 4, 127) FCW, FDW, BCW, BDW of the four large veins [W/m^2], all at
    mid-vessel.
    """
    if network is None:
        from .. import io

        network = io.load_network()
    la = [int(i) for i in network.la_outlets]
    shapes = {"p_mpa": (128,), "cs": (27,), "dwss_cap": (8, 2), "dp_root": (8, 2),
              "dcs": (8, 2, 2, 50), "q_la": (4,), "wia_la": (4, 4, 127)}
    if record is None:
        return {k: np.full(s, np.nan, dtype=np.float32) for k, s in shapes.items()}
    r = {k: np.asarray(v) for k, v in record.items()}
    out = {
        "p_mpa": r["pressure"][network.inflow, _MID],
        "cs": r["cs"][:, _MID],
        "dwss_cap": r["distal_wss"][:, 0, :, -1],
        "dp_root": r["distal_pressure"][:, 0, :, 0],
        "dcs": r["distal_cs"],
        "q_la": r["flow"][la, _MID].mean(axis=-1),
        "wia_la": np.stack([r[w][la, _MID] for w in ("fcw", "fdw", "bcw", "bdw")], axis=1),
    }
    return {k: np.asarray(v, dtype=np.float32) for k, v in out.items()}


def slim(data: Mapping[str, np.ndarray], tree: int = 0) -> dict[str, np.ndarray]:
    """The stored outputs reduced to what the report and docs/study/differences.md use (the
    shipped ``attribution.npz``): the distal CS of one tree (default RIA-D1), and of the
    wave intensities the peak |intensity| per large vein and wave type."""
    out = {}
    for key, value in data.items():
        run, name = key.split("/")
        if name == "dcs":
            value = np.asarray(value)[:, tree]
        elif name == "wia_la":
            out[f"{run}/wia_peak"] = np.abs(np.asarray(value)).max(axis=-1).astype(np.float32)
            continue
        out[key] = np.asarray(value, dtype=np.float32)
    return out


def _scalars(data: Mapping[str, np.ndarray], run: str, is_vein: np.ndarray,
             tree: int) -> dict[str, np.ndarray]:
    """Headline scalars per point (rows) of one run."""
    p = np.asarray(data[f"{run}/p_mpa"], dtype=float)
    cs = np.asarray(data[f"{run}/cs"], dtype=float)
    w = np.asarray(data[f"{run}/dwss_cap"], dtype=float)
    return {
        "mpa_sys": p.max(axis=-1), "mpa_dia": p.min(axis=-1), "mpa_mean": p.mean(axis=-1),
        "cs_art": cs[:, ~is_vein].mean(axis=-1), "cs_ven": cs[:, is_vein].mean(axis=-1),
        "wss_cap_alpha": w[:, tree, 0], "wss_cap_beta": w[:, tree, 1],
        # peak |BDW| (the paper's BEW) of the LIV, from slim()'s wia_peak (vein, wave)
        "bew_liv": np.asarray(data[f"{run}/wia_peak"], dtype=float)[:, 0, 3] / 1e3,
    }


def _ranking(X: np.ndarray, y: np.ndarray, names: list[str],
             bounds: Mapping[str, tuple[float, float]]) -> list[str]:
    """Parameters by decreasing first-order index of a degree-1 (linear) PCE fitted by
    least squares (exact for a linear model; for the small ensembles here the ranking of
    the dominant parameters)."""
    from .pce import fit_pce

    ok = np.isfinite(y)
    if ok.sum() < 2 * (len(names) + 1):  # too few points for a linear fit
        return []
    pce = fit_pce(X[ok], y[ok, None], {k: bounds[k] for k in names}, 1, names=names)
    first = np.asarray(pce.first_order())[:, 0]
    return [names[i] for i in np.argsort(-first, kind="stable")]


def effects(design: Mapping[str, Any], data: Mapping[str, np.ndarray],
            tree: int = 0) -> list[dict[str, Any]]:
    """The attribution table: one row per run.

    Row 0 of every array is the nominal point, rows 1.. the prior design. For each run:
    the nominal value of every headline output and, over the prior points where the run and
    its base both solved, the change of its prior mean and sd from the base (``reference``
    for '+fix', ``corrected`` for '-fix'); the ranking (top three by a linear fit) of the
    MPA mean pressure and the arterial and venous CS. ``tree`` picks the tree of the
    capillary WSS (0: RIA_D1, as in Fig. 8).
    """
    from .. import io
    from ..params import bounds as prior_bounds

    net = io.load_network()
    is_vein = np.asarray(net.is_vein, dtype=bool)
    names = list(design["names"])
    X = np.asarray(design["X"], dtype=float)
    bounds = prior_bounds()
    runs = sorted({k.split("/")[0] for k in data}, key=_run_order)
    vals = {r: _scalars(data, r, is_vein, tree) for r in runs}
    rows = []
    for run in runs:
        base = run if run in ("reference", "corrected") else (
            "reference" if run.startswith("+") else "corrected")
        v, b = vals[run], vals[base]
        ok = np.ones(len(X), dtype=bool)
        for key in HEADLINE:
            ok &= np.isfinite(v[key][1:]) & np.isfinite(b[key][1:])
        row: dict[str, Any] = {"run": run, "base": base, "n": int(ok.sum()),
                               "failed": int((~np.isfinite(v["mpa_mean"][1:])).sum())}
        for key in HEADLINE:
            row[f"{key}_nominal"] = float(v[key][0])
            row[f"{key}_dnominal"] = float(v[key][0] - b[key][0])
            row[f"{key}_mean"] = float(np.mean(v[key][1:][ok]))
            row[f"{key}_dmean"] = float(np.mean(v[key][1:][ok] - b[key][1:][ok]))
            row[f"{key}_sd"] = float(np.std(v[key][1:][ok], ddof=1))
            row[f"{key}_dsd"] = row[f"{key}_sd"] - float(np.std(b[key][1:][ok], ddof=1))
        for key in ("mpa_mean", "cs_art", "cs_ven"):
            row[f"rank_{key}"] = _ranking(X[ok], v[key][1:][ok], names, bounds)[:3]
        rows.append(row)
    return rows


def _run_order(run: str) -> tuple:
    fixes = list(FIXES)
    if run in ("reference", "corrected"):
        return (0, run != "reference", 0)
    return (1 + (run[0] == "-"), fixes.index(run[1:]), 0)


def _fmt(x: float, d: int = 2) -> str:
    if not math.isfinite(x):
        return "–"
    return f"{x:+.{d}f}" if d >= 0 else f"{x:.3g}"


_SHORT = {"alpha": "α", "beta": "β", "lrr_A": "ℓrr,A", "lrr_V": "ℓrr,V", "r_min": "r_min",
          "K_A": "K_A", "K_ST": "K_ST", "K_V": "K_V"}


def report_tables(design: Mapping[str, Any], data: Mapping[str, np.ndarray]) -> tuple[str, str]:
    """The attribution table as Markdown and CSV (rows of :func:`effects`)."""
    rows = effects(design, data)
    n = len(design["X"])
    head = ("| run | MPA sys | MPA dia | MPA mean | CS art mean | CS art sd | CS ven mean | "
            "CS ven sd | WSS cap α | WSS cap β | BEW LIV | top 3, MPA mean p | top 3, CS art | "
            "top 3, CS ven | n |")
    lines = [
        "Each cell: nominal point / prior mean, as values for the two presets and as changes "
        "from the base preset for the one-fix runs ('+fix': on alone in reference; '-fix': "
        "off alone in corrected). The CS sd columns: the prior sd (its change). Prior "
        f"statistics over the points of the {n}-point design where the run and its base both "
        "solved (n). MPA pressure at mid-vessel [mmHg]; CS averaged over the 15 arteries / "
        "12 veins [%]; WSS at the capillary end of the RIA-D1 tree [dyn/cm²]; rankings: "
        "the three largest first-order indices of a linear fit over the design; BEW LIV: peak "
        "backward decompression wave intensity of the LIV [kW/m²].",
        "",
        head,
        "|" + "---|" * 15,
    ]
    csv = ["run,base,n,failed," + ",".join(
        f"{k}_{s}" for k in HEADLINE for s in ("nominal", "dnominal", "mean", "dmean", "sd",
                                               "dsd")) + ",rank_mpa_mean,rank_cs_art,rank_cs_ven"]
    def cell(r: Mapping[str, Any], key: str, stat: str = "mean") -> str:
        preset_row = r["run"] in ("reference", "corrected")
        if stat == "sd":  # a prior statistic only
            return f"{r[f'{key}_sd']:.3g}" if preset_row else _fmt(r[f"{key}_dsd"])
        if preset_row:
            return f"{r[f'{key}_nominal']:.3g} / {r[f'{key}_{stat}']:.3g}"
        return f"{_fmt(r[f'{key}_dnominal'])} / {_fmt(r[f'{key}_d{stat}'])}"

    for r in rows:

        ranks = [" > ".join(_SHORT[p] for p in r[f"rank_{k}"]) or "–"
                 for k in ("mpa_mean", "cs_art", "cs_ven")]
        lines.append(
            f"| {r['run']} | {cell(r, 'mpa_sys')} | {cell(r, 'mpa_dia')} | "
            f"{cell(r, 'mpa_mean')} | {cell(r, 'cs_art')} | {cell(r, 'cs_art', 'sd')} | "
            f"{cell(r, 'cs_ven')} | {cell(r, 'cs_ven', 'sd')} | {cell(r, 'wss_cap_alpha')} | "
            f"{cell(r, 'wss_cap_beta')} | {cell(r, 'bew_liv')} | "
            f"{ranks[0]} | {ranks[1]} | {ranks[2]} | {r['n']} |")
        csv.append(",".join([r["run"], r["base"], str(r["n"]), str(r["failed"])]
                            + [f"{r[f'{k}_{s}']:.6g}" for k in HEADLINE
                               for s in ("nominal", "dnominal", "mean", "dmean", "sd", "dsd")]
                            + [" > ".join(r[f"rank_{k}"]) for k in
                               ("mpa_mean", "cs_art", "cs_ven")]))
    return "\n".join(lines) + "\n", "\n".join(csv) + "\n"
