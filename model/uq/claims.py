"""Every quantitative claim of the paper's Results, checked against a surrogate.

Colebank & Chesler (2024), sections 3.1-3.6 (and the Discussion's numbers about the same
figures): one :class:`Claim` per statement, with the paper's value, how ours is computed, a
stated tolerance and a verdict. :func:`comparison` evaluates all claims for the shipped
paper-study surrogates of both presets; :func:`comparison_tables` renders the Markdown and CSV
of ``docs/study/comparison.md`` (``python -m model study --compare``;
``tests/uq/test_comparison.py`` regenerates it and compares with the committed file).

Tolerances (decided here; the paper gives none):

* a range "a-b" read off a figure: ours (the range over the vessels or trees the claim is
  about) inside [a, b] widened by 10 % of each end;
* "about x": within 15 % of x;
* "on the order of 10^k": the exponent k in scientific notation (10^k <= x < 10^(k+1));
* "about x" for a small number read off a log axis (flow sd 4e-4): within half a decade;
* qualitative claims (an ordering, a ranking, "larger than", "dominates", "minimal"): the
  stated relation, with the threshold given in the claim's tolerance text.

Verdicts: **reproduced** (within the tolerance), **differs, explained** (outside it, and
the cause is established by a computation documented in ``docs/study/differences.md`` or,
for the corrected preset where the reference preset reproduces the claim, by the fixes of
``docs/study/attribution.md``), **differs, open** (outside it, cause not established).

Proximal quantities are at mid-vessel, distal ones in the paper's Fig.-8 tree (RIA-D1) with
the range over the eight trees shown beside it; means and sds are the surrogate's prior
moments; Sobol' indices are those of Figs. 6, 7, 9 (:mod:`model.uq.analysis`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..labels import PARAMETER_LABELS
from .analysis import (
    _coords,
    _ejection_end,
    _network,
    _vessel_sets,
    distal_index_summary,
    proximal_index_summary,
)

__all__ = ["CLAIMS", "Claim", "comparison", "comparison_tables"]

REPRODUCED, EXPLAINED, OPEN = "reproduced", "differs, explained", "differs, open"
FIG8_TREE = "RIA_D1"
STIFFNESS = ("K_A", "K_ST", "K_V")


def _lab(names) -> str:
    return ", ".join(PARAMETER_LABELS.get(n, n) for n in names)


def _in_range(lo: float, hi: float, a: float, b: float, widen: float = 0.10) -> bool:
    return lo >= a * (1 - widen) and hi <= b * (1 + widen)


def _rng(lo: float, hi: float, fmt: str = "{:.3g}") -> str:
    if math.isclose(lo, hi, rel_tol=5e-3, abs_tol=1e-12):
        return fmt.format(lo)
    return f"{fmt.format(lo)}–{fmt.format(hi)}"


class Context:
    """Arrays and summaries of one surrogate that the claims share."""

    def __init__(self, surrogate, fig2: Mapping | None = None, network=None) -> None:
        self.sur = surrogate
        self.fig2 = fig2
        self.net = _network(network)
        self.sets = _vessel_sets(self.net)
        self.names = list(self.net.names)
        self.loc = _coords(surrogate, "pressure", "location").index("mid")
        self.t = np.asarray(_coords(surrogate, "pressure", "time"), dtype=float)
        self.trees = _coords(surrogate, "distal_cs", "tree")
        self.tree = self.trees.index(FIG8_TREE)

    def v(self, name: str) -> int:
        return self.names.index(name)

    def m(self, group: str) -> np.ndarray:
        return np.asarray(self.sur.mean[group], dtype=float)

    def s(self, group: str) -> np.ndarray:
        return np.asarray(self.sur.sd[group], dtype=float)

    def prox(self, group: str, vessels: list[str], stat: str = "m") -> np.ndarray:
        a = self.m(group) if stat == "m" else self.s(group)
        return a[[self.v(x) for x in vessels], self.loc]

    @cached_property
    def ejection_end(self) -> float:
        return _ejection_end(self.t, self.m("flow")[self.net.inflow, self.loc])

    def summary(self, group: str, kind: str):
        key = ("p", group, kind)
        cache = self.__dict__.setdefault("_summaries", {})
        if key not in cache:
            cache[key] = proximal_index_summary(self.sur, group, self.sets[kind], "mid")
        return cache[key]

    def dsummary(self, group: str, side: str, pathway: str):
        key = ("d", group, side, pathway)
        cache = self.__dict__.setdefault("_summaries", {})
        if key not in cache:
            cache[key] = distal_index_summary(self.sur, group, side, pathway)
        return cache[key]

    def pointwise_summary(self, side: str, pathway: str, point: int = -1):
        """Ordinary indices of distal CS at one profile point, over the eight trees (the
        paper's micro bar-plot convention, numerics §10, Q22b)."""
        from .analysis import IndexSummary

        first, total = self.sur.sobol("distal_cs", side=side, pathway=pathway)
        first, total = np.asarray(first)[:, :, point], np.asarray(total)[:, :, point]
        return IndexSummary.of(self.sur.names, first, total, self.trees)

    def rank(self, summary, k: int | None = None) -> list[str]:
        r = summary.ranking()
        return r if k is None else r[:k]

    def st(self, summary, name: str, stat: str = "median") -> float:
        i = summary.names.index(name)
        return float(getattr(summary, f"total_{stat}")[i])

    def distal(self, group: str, side: int, pathway: int, stat: str = "m") -> np.ndarray:
        """(8 trees, 50 points)."""
        a = self.m(group) if stat == "m" else self.s(group)
        return a[:, side, pathway]

    def cov(self, group: str, side: int, pathway: int) -> np.ndarray:
        return self.distal(group, side, pathway, "s") / np.abs(self.distal(group, side,
                                                                            pathway))


@dataclass(frozen=True)
class Claim:
    """One quantitative statement of the paper.

    ``evaluate(ctx)`` returns ``(ours, ok)``: the display string of our value and whether
    it is within ``tolerance``. ``explained`` (optional) names the section of
    ``docs/study/differences.md`` that establishes why the reference preset differs.
    """

    id: str
    section: str
    claim: str
    paper: str
    tolerance: str
    evaluate: Callable[[Context], tuple[str, bool]]
    explained: str | None = None


CLAIMS: list[Claim] = []


def claim(id: str, section: str, text: str, paper: str, tolerance: str,
          explained: str | None = None):
    def deco(fn):
        CLAIMS.append(Claim(id, section, text, paper, tolerance, fn, explained))
        return fn
    return deco


# --------------------------------------------------------------------------- 3.1, Fig. 2


def _fig2_last(ctx: Context) -> tuple[dict, int]:
    e = {int(d): {int(n): v for n, v in sizes.items()} for d, sizes in ctx.fig2.items()}
    n = max(set.intersection(*(set(s) for s in e.values())))
    return e, n


def _no_fig2(ctx: Context) -> tuple[str, bool] | None:
    """A reason the Fig. 2 claims cannot be checked (no data, or a study without degrees 2
    and 4 at 990+ runs, e.g. a quick one), else None."""
    if not ctx.fig2:
        return ("no Fig. 2 data", False)
    e = {int(d): {int(n) for n in sizes} for d, sizes in ctx.fig2.items()}
    if not {2, 4} <= set(e) or not any(n >= 2 * 495 for n in e[4]):
        return ("no K = 2 and K = 4 fits at 990+ runs", False)
    return None


@claim("F2-1", "3.1 Fig. 2", "K = 4 has the best validation accuracy across all four "
       "quantities", "K = 4 best", "at the full training size, for every quantity and vessel "
       "(MPA, 4 large veins), K = 4 has the smallest MSE or is within 1 % of it (a tie)")
def _(ctx):
    if (r := _no_fig2(ctx)):
        return r
    e, n = _fig2_last(ctx)
    cases = [(q, v) for q in e[4][n] for v in e[4][n][q]]
    best = [(q, v) for q, v in cases if min(e, key=lambda d: e[d][n][q][v]) == 4]
    tied = [(q, v) for q, v in cases
            if e[4][n][q][v] <= 1.01 * min(e[d][n][q][v] for d in e)]
    ties = [f"{q} {v}" for q, v in tied if (q, v) not in best]
    return (f"K = 4 smallest in {len(best)}/{len(cases)} (n = {n})"
            + (f", tied in {', '.join(ties)}" if ties else "")), len(tied) == len(cases)


@claim("F2-2", "3.1 Fig. 2", "The difference between K = 2, 3, 4 is most apparent for MPA "
       "pressure, MPA CS and pulmonary venous flow", "MPA p, MPA CS, venous Q",
       "those three have the largest MSE(K=2)/MSE(K=4) ratios: each of them (venous flow: "
       "the median over the four veins) above every other quantity-vessel pair's median")
def _(ctx):
    if (r := _no_fig2(ctx)):
        return r
    e, n = _fig2_last(ctx)
    ratio = {(q, v): e[2][n][q][v] / e[4][n][q][v] for q in e[4][n] for v in e[4][n][q]}
    veins = [v for v in e[4][n]["flow"] if v != "MPA"]
    claimed = {"MPA pressure": ratio[("pressure", "MPA")], "MPA CS": ratio[("cs", "MPA")],
               "venous flow": float(np.median([ratio[("flow", v)] for v in veins]))}
    others = [r for (q, v), r in ratio.items()
              if (q, v) not in {("pressure", "MPA"), ("cs", "MPA")}
              and not (q == "flow" and v != "MPA")]
    ok = min(claimed.values()) > float(np.median(others))
    shown = ", ".join(f"{k} {x:.2g}" for k, x in claimed.items())
    return f"ratios: {shown}; others median {np.median(others):.2g}", ok


@claim("F2-3", "3.1 Fig. 2", "Some improvement with more training data, though the degree "
       "has a larger effect", "degree > size", "median over quantity-vessel pairs of "
       "MSE(K=2)/MSE(K=4) at full size exceeds that of MSE(n0)/MSE(full) for K = 4, and the "
       "latter > 1; n0 the smallest size with at least twice K = 4's 495 terms (below it "
       "OLS nearly interpolates and its error explodes)")
def _(ctx):
    if (r := _no_fig2(ctx)):
        return r
    e, n = _fig2_last(ctx)
    n0 = min(k for k in e[4] if k >= 2 * 495)
    deg = [e[2][n][q][v] / e[4][n][q][v] for q in e[4][n] for v in e[4][n][q]]
    size = [e[4][n0][q][v] / e[4][n][q][v] for q in e[4][n] for v in e[4][n][q]]
    d, s = float(np.median(deg)), float(np.median(size))
    return f"degree ×{d:.2g}, size {n0}→{n} ×{s:.2g}", d > s > 1.0


# --------------------------------------------------------------------------- 3.2, Figs. 3-4


def _cov_time(ctx: Context, group: str, vessels: list[str]) -> np.ndarray:
    """Cycle-mean sd over cycle-mean |mean| per vessel."""
    return (ctx.prox(group, vessels, "s").mean(axis=-1)
            / np.abs(ctx.prox(group, vessels)).mean(axis=-1))


@claim("F3-1", "3.2 Fig. 3", "Flow uncertainty, especially in the MPA, is small compared to "
       "pressure", "CoV(Q) < CoV(p)", "cycle-mean sd / cycle-mean |mean| of flow below that of "
       "pressure in MPA, LPA, RPA; MPA flow's the smallest")
def _(ctx):
    v = ["MPA", "LPA", "RPA"]
    q, p = _cov_time(ctx, "flow", v), _cov_time(ctx, "pressure", v)
    ok = bool(np.all(q < p)) and int(np.argmin(q)) == 0
    return "CoV Q " + "/".join(f"{x:.2g}" for x in q) + ", p " + "/".join(
        f"{x:.2g}" for x in p), ok


@claim("F3-2", "3.2 Fig. 3", "Proximal arterial WSS: most variability during peak systole",
       "sd(WSS) peaks at peak systole", "the largest WSS sd falls in peak systole: where the "
       "vessel's mean flow is at least 75 % of its peak, MPA, LPA, RPA")
def _(ctx):
    out, ok = [], True
    for v in ("MPA", "LPA", "RPA"):
        k = int(np.argmax(ctx.prox("wss", [v], "s")[0]))
        q = ctx.prox("flow", [v])[0]
        frac = float(q[k] / q.max())
        out.append(f"{frac:.2f}")
        ok &= frac >= 0.75
    return "Q/Q_peak at max sd(WSS): " + "/".join(out), ok


@claim("F3-3", "3.2", "Average proximal arterial CS", "4.3–4.5 %", "range over the 15 "
       "arteries inside 4.3–4.5 ± 10 %")
def _(ctx):
    a = ctx.prox("cs", ctx.sets["arteries"])
    return _rng(a.min(), a.max()) + " %", _in_range(a.min(), a.max(), 4.3, 4.5)


@claim("F3-4", "3.2", "Standard deviation of proximal arterial CS", "0.25 %", "range over "
       "the arteries within 0.25 ± 15 %", explained="cs-sd")
def _(ctx):
    a = ctx.prox("cs", ctx.sets["arteries"], "s")
    return _rng(a.min(), a.max()) + " %", _in_range(a.min(), a.max(), 0.25, 0.25, 0.15)


@claim("F4-1", "3.2 Fig. 4", "Venous pressure has small uncertainty (LA pressure boundary "
       "condition)", "small", "cycle-mean sd in each large vein below 10 % of the MPA's")
def _(ctx):
    s = ctx.prox("pressure", ctx.sets["large_veins"], "s").mean(axis=-1)
    ref = ctx.prox("pressure", ["MPA"], "s").mean()
    return f"{_rng(s.min(), s.max())} vs MPA {ref:.3g} mmHg", bool(np.all(s < 0.1 * ref))


@claim("F4-2", "3.2 Fig. 4", "Venous flow is negligible or slightly negative at the start of "
       "ventricular contraction, then rises", "≈0 then rising", "mean flow over the first 5 % "
       "of the cycle below 25 % of its peak, in each large vein, the peak after it")
def _(ctx):
    out, ok = [], True
    k = max(1, int(0.05 * len(ctx.t)))
    for v in ctx.sets["large_veins"]:
        q = ctx.prox("flow", [v])[0]
        frac = float(q[:k].mean() / q.max())
        out.append(f"{frac:.2f}")
        ok &= frac < 0.25 and int(np.argmax(q)) > k
    return "early/peak " + "/".join(out), ok


@claim("F4-3", "3.2 Fig. 4", "Flow into the RPA is greater than into the LPA", "Q_RPA > "
       "Q_LPA", "cycle-mean flows")
def _(ctx):
    r, le = (float(ctx.prox("flow", [v]).mean()) for v in ("RPA", "LPA"))
    return f"{r:.1f} vs {le:.1f} mL/s", r > le


@claim("F4-4", "3.2 Fig. 4", "Right pulmonary veins carry more than the left ones combined",
       "RIV+RSV > LIV+LSV", "cycle-mean flows")
def _(ctx):
    f = {v: float(ctx.prox("flow", [v]).mean()) for v in ctx.sets["large_veins"]}
    r, le = f["RIV"] + f["RSV"], f["LIV"] + f["LSV"]
    return f"{r:.1f} vs {le:.1f} mL/s", r > le


@claim("F4-5", "3.2 Fig. 4", "Venous flow uncertainty bounds are larger than the arterial "
       "ones", "sd(Q) veins > arteries", "median over the large veins of the cycle-mean flow "
       "sd above that over MPA, LPA, RPA")
def _(ctx):
    a = float(np.median(ctx.prox("flow", ["MPA", "LPA", "RPA"], "s").mean(axis=-1)))
    v = float(np.median(ctx.prox("flow", ctx.sets["large_veins"], "s").mean(axis=-1)))
    return f"{v:.3g} vs {a:.3g} mL/s", v > a


@claim("F4-6", "3.2 Fig. 4", "LSV flow and WSS are smaller than the LIV's", "LSV < LIV",
       "cycle-mean flow and WSS")
def _(ctx):
    q = [float(ctx.prox("flow", [v]).mean()) for v in ("LSV", "LIV")]
    w = [float(ctx.prox("wss", [v]).mean()) for v in ("LSV", "LIV")]
    return (f"Q {q[0]:.1f} vs {q[1]:.1f} mL/s, WSS {w[0]:.2g} vs {w[1]:.2g} dyn/cm²",
            q[0] < q[1] and w[0] < w[1])


@claim("F4-7", "3.2", "Average proximal venous CS", "1.2–1.3 %", "range over the 12 veins "
       "inside 1.2–1.3 ± 10 %")
def _(ctx):
    a = ctx.prox("cs", ctx.sets["veins"])
    return _rng(a.min(), a.max()) + " %", _in_range(a.min(), a.max(), 1.2, 1.3)


@claim("F4-8", "3.2", "Standard deviation of proximal venous CS", "0.02–0.03 %", "range over "
       "the veins inside 0.02–0.03 ± 10 %", explained="cs-sd")
def _(ctx):
    a = ctx.prox("cs", ctx.sets["veins"], "s")
    return _rng(a.min(), a.max()) + " %", _in_range(a.min(), a.max(), 0.02, 0.03)


@claim("D-1", "4 (Fig. 3)", "Proximal arterial pressure sd", "20–35 mmHg", "min over time "
       "of the smallest to max over time of the largest, over the 15 arteries, inside "
       "20–35 ± 10 %")
def _(ctx):
    s = ctx.prox("pressure", ctx.sets["arteries"], "s")
    return _rng(s.min(), s.max(), "{:.1f}") + " mmHg", _in_range(s.min(), s.max(), 20, 35)


@claim("D-2", "4 (Fig. 4)", "Time-averaged proximal venous flow: CoV", "2–17 %", "CoV (sd / "
       "mean) of the cycle-mean flow, from the surrogate sampled at 2048 prior points, range "
       "over the 12 veins inside 2–17 ± 10 %")
def _(ctx):
    veins = ctx.sets["veins"]
    cov = _cycle_mean_cov(ctx, "flow", veins)
    return _rng(100 * cov.min(), 100 * cov.max(), "{:.2g}") + " %", _in_range(
        100 * cov.min(), 100 * cov.max(), 2, 17)


def _cycle_mean_cov(ctx: Context, group: str, vessels: list[str]) -> np.ndarray:
    """CoV of the cycle-mean of a series, by sampling the surrogate (2048 Sobol' points)."""
    y = _samples(ctx, group)[:, [ctx.v(v) for v in vessels], ctx.loc].mean(axis=-1)
    return y.std(axis=0, ddof=1) / np.abs(y.mean(axis=0))


def _samples(ctx: Context, group: str, n: int = 2048) -> np.ndarray:
    cache = ctx.__dict__.setdefault("_samples", {})
    if group not in cache:
        from .analysis import prior_samples

        cache[group] = prior_samples(ctx.sur, group, n=n)
    return cache[group]


# --------------------------------------------------------------------------- 3.3, Fig. 5


def _wave(ctx: Context, w: str, v: str) -> np.ndarray:
    return ctx.prox(w, [v])[0]


def _tw(ctx: Context, k: int) -> float:
    dt = float(ctx.t[1] - ctx.t[0])
    return float(ctx.t[k] + 0.5 * dt)


@claim("F5-1", "3.3 Fig. 5", "Arterial FCWs occur during ventricular ejection", "FCW in "
       "ejection", "peak of the mean FCW before the end of ejection (MPA flow < 10 % of peak), "
       "MPA, LPA, RPA")
def _(ctx):
    ts = [_tw(ctx, int(np.argmax(_wave(ctx, "fcw", v)))) for v in ("MPA", "LPA", "RPA")]
    return ("t(FCW peak) " + "/".join(f"{x:.2f}" for x in ts)
            + f" s, ejection ends {ctx.ejection_end:.2f} s"), max(ts) < ctx.ejection_end


@claim("F5-2", "3.3 Fig. 5", "Slight arterial BEWs during ejection, in general minimal",
       "slight", "peak |BDW| during ejection below 10 % of the peak FCW, MPA, LPA, RPA")
def _(ctx):
    r = []
    sel = ctx.t[:-1] < ctx.ejection_end
    for v in ("MPA", "LPA", "RPA"):
        f = _wave(ctx, "fcw", v).max()
        r.append(float(np.abs(_wave(ctx, "bdw", v)[sel]).max() / f))
    return "BEW in ejection / FCW " + "/".join(f"{x:.3f}" for x in r), max(r) < 0.10


@claim("D-4", "4 (Fig. 5)", "Arterial BEW and BCW minimal (Discussion, after Mynard & "
       "Smolich)", "minimal", "peak |BDW| and |BCW| over the cycle below 10 % of the peak "
       "FCW, MPA, LPA, RPA")
def _(ctx):
    r = []
    for v in ("MPA", "LPA", "RPA"):
        f = _wave(ctx, "fcw", v).max()
        r.append(max(np.abs(_wave(ctx, "bdw", v)).max(), np.abs(_wave(ctx, "bcw", v)).max()) / f)
    return "backward/FCW " + "/".join(f"{x:.2f}" for x in r), max(r) < 0.10


@claim("F5-3", "3.3 Fig. 5", "Arterial FEWs follow the FCW", "FEW after FCW", "peak of the "
       "mean FDW after that of the FCW, MPA, LPA, RPA")
def _(ctx):
    d = [_tw(ctx, int(np.argmax(_wave(ctx, "fdw", v))))
         - _tw(ctx, int(np.argmax(_wave(ctx, "fcw", v)))) for v in ("MPA", "LPA", "RPA")]
    return "t(FDW) − t(FCW) " + "/".join(f"{x:+.2f}" for x in d) + " s", min(d) > 0


@claim("F5-4", "3.3 Fig. 5", "Arterial wave magnitudes decrease further down the tree",
       "decreasing", "peak FCW of every artery below its parent's (14 daughter-parent pairs)")
def _(ctx):
    net = ctx.net
    pairs = [(i, int(net.parent[i])) for i in range(net.n_vessels)
             if not net.is_vein[i] and int(net.parent[i]) >= 0]
    p = ctx.m("fcw")[:, ctx.loc].max(axis=-1)
    bad = [f"{ctx.names[i]} > {ctx.names[j]}" for i, j in pairs if p[i] >= p[j]]
    return (f"{len(pairs) - len(bad)}/{len(pairs)} smaller than the parent"
            + (f" (not: {', '.join(bad)})" if bad else "")), not bad


@claim("F5-5", "3.3 Fig. 5", "Veins: a small BCW at the initial upstroke of venous pressure",
       "early BCW", "|BCW| has an interior local maximum (a wave) in the first 15 % of the "
       "cycle, below 25 % of the vein's largest wave (small), each large vein")
def _(ctx):
    from scipy.signal import find_peaks

    out, ok = [], True
    k = int(0.15 * len(ctx.t))
    for v in ctx.sets["large_veins"]:
        big = max(np.abs(_wave(ctx, w, v)).max() for w in ("fcw", "fdw", "bcw", "bdw"))
        b = np.abs(_wave(ctx, "bcw", v)[:k]) / big
        peaks, _ = find_peaks(b)
        size = float(b[peaks].max()) if peaks.size else 0.0
        out.append(f"{size:.3f}")
        ok &= peaks.size > 0 and size < 0.25
    return "early BCW peak / largest " + "/".join(out), ok


@claim("F5-6", "3.3 Fig. 5", "Veins: the BEWs are the largest waves (also Discussion)",
       "BEW largest", "peak |BDW| the largest of the four mean waves, each large vein")
def _(ctx):
    out, ok = [], True
    for v in ctx.sets["large_veins"]:
        peaks = {w: float(np.abs(_wave(ctx, w, v)).max()) for w in ("fcw", "fdw", "bcw", "bdw")}
        top = max(peaks, key=peaks.get)
        out.append(f"{v} {top.upper()}")
        ok &= top == "bdw"
    return "largest: " + ", ".join(out), ok


@claim("F5-7", "3.3 Fig. 5", "All four veins show a BCW at the end of the cycle (atrial "
       "contraction)", "late BCW", "a BCW of at least 5 % of the vein's largest wave in the "
       "last 15 % of the cycle, each large vein")
def _(ctx):
    out, ok = [], True
    k = int(0.85 * len(ctx.t))
    for v in ctx.sets["large_veins"]:
        big = max(np.abs(_wave(ctx, w, v)).max() for w in ("fcw", "fdw", "bcw", "bdw"))
        frac = float(np.abs(_wave(ctx, "bcw", v)[k:]).max() / big)
        out.append(f"{frac:.2f}")
        ok &= frac >= 0.05
    return "late BCW / largest " + "/".join(out), ok


@claim("F5-8", "3.3 Fig. 5", "LIV and RIV have larger BEWs than LSV and RSV", "LIV, RIV > "
       "LSV, RSV", "peak |BDW|")
def _(ctx):
    p = {v: float(np.abs(_wave(ctx, "bdw", v)).max()) / 1e3 for v in ctx.sets["large_veins"]}
    ok = min(p["LIV"], p["RIV"]) > max(p["LSV"], p["RSV"])
    return ", ".join(f"{v} {x:.3g}" for v, x in p.items()) + " kW/m²", ok


@claim("F5-9", "3.3", "LIV, RIV and their first daughters show the largest waves of all four "
       "types", "LIV, RIV, LIV D1, RIV D1", "for every wave type, the four largest peak "
       "|intensities| among the 12 veins are those four vessels")
def _(ctx):
    want = {"LIV", "RIV", "LIV_D1", "RIV_D1"}
    hits = 0
    for w in ("fcw", "fdw", "bcw", "bdw"):
        p = {v: float(np.abs(_wave(ctx, w, v)).max()) for v in ctx.sets["veins"]}
        hits += set(sorted(p, key=p.get)[-4:]) == want
    return f"{hits}/4 wave types", hits == 4


@claim("F5-10", "3.3 Fig. 5", "In the LSV the BEW and FEW occur at nearly the same time",
       "t(BEW) ≈ t(FEW)", "peaks of the mean BDW and FDW within 0.05 s")
def _(ctx):
    d = _tw(ctx, int(np.argmax(np.abs(_wave(ctx, "bdw", "LSV"))))) - _tw(
        ctx, int(np.argmax(_wave(ctx, "fdw", "LSV"))))
    return f"{d:+.2f} s", abs(d) <= 0.05


@claim("F5-11", "3.3 Fig. 5", "LIV, RIV, RSV show a FEW and a BCW between t = 0.3 and 0.6 s",
       "FEW, BCW in 0.3–0.6 s", "in each of the three veins, the mean FDW and |BCW| reach at "
       "least 5 % of the vein's largest wave somewhere in 0.3–0.6 s")
def _(ctx):
    sel = (ctx.t[:-1] >= 0.3) & (ctx.t[:-1] <= 0.6)
    out, ok = [], True
    for v in ("LIV", "RIV", "RSV"):
        big = max(np.abs(_wave(ctx, w, v)).max() for w in ("fcw", "fdw", "bcw", "bdw"))
        f = float(_wave(ctx, "fdw", v)[sel].max() / big)
        b = float(np.abs(_wave(ctx, "bcw", v)[sel]).max() / big)
        out.append(f"{v} {f:.2f}/{b:.2f}")
        ok &= f >= 0.05 and b >= 0.05
    return "FEW/BCW share " + ", ".join(out), ok


# --------------------------------------------------------------------------- 3.4, Figs. 6-7


@claim("F6-1", "3.4 Fig. 6", "Arterial pressure indices nearly identical in all arteries",
       "negligible whiskers", "range (max − min over arteries) of every S_T below 0.05")
def _(ctx):
    s = ctx.summary("pressure", "arteries")
    w = float(np.max(s.total_max - s.total_min))
    return f"largest range {w:.3f}", w < 0.05


@claim("F6-2", "3.4 Fig. 6", "Arterial pressure: α and β most influential, then r_min, "
       "ℓrr,A, ℓrr,V", "α, β > r_min, ℓrr,A, ℓrr,V", "median S_T: the top two are {α, β} and "
       "the next three {r_min, ℓrr,A, ℓrr,V} (as sets)")
def _(ctx):
    r = ctx.rank(ctx.summary("pressure", "arteries"))
    ok = set(r[:2]) == {"alpha", "beta"} and set(r[2:5]) == {"r_min", "lrr_A", "lrr_V"}
    return " > ".join(PARAMETER_LABELS[n] for n in r[:5]), ok


@claim("F6-3", "3.4 Fig. 6", "Flow and WSS indices vary more over the arteries than "
       "pressure's", "more variability", "largest S_T range of flow and of WSS above that of "
       "pressure")
def _(ctx):
    w = {g: float(np.max(ctx.summary(g, "arteries").total_max
                         - ctx.summary(g, "arteries").total_min))
         for g in ("pressure", "flow", "wss")}
    return "ranges p/Q/WSS " + "/".join(f"{x:.2f}" for x in w.values()), (
        w["flow"] > w["pressure"] and w["wss"] > w["pressure"])


@claim("F6-4", "3.4 Fig. 6", "Arterial CS parallels pressure, but K_A and K_ST matter more "
       "for CS", "K_A, K_ST: S_T(CS) > S_T(p)", "median S_T of K_A and of K_ST larger for CS "
       "than for pressure; the top parameter the same")
def _(ctx):
    c, p = ctx.summary("cs", "arteries"), ctx.summary("pressure", "arteries")
    ka = (ctx.st(c, "K_A"), ctx.st(p, "K_A"))
    ks = (ctx.st(c, "K_ST"), ctx.st(p, "K_ST"))
    ok = ka[0] > ka[1] and ks[0] > ks[1] and ctx.rank(c, 1) == ctx.rank(p, 1)
    return (f"K_A {ka[0]:.2f} vs {ka[1]:.2f}, K_ST {ks[0]:.2f} vs {ks[1]:.2f}; top "
            f"{_lab(ctx.rank(c, 1))} vs {_lab(ctx.rank(p, 1))}"), ok


@claim("F6-5", "3.4 Fig. 6", "Venous pressure: largest S_T for α, ℓrr,V and β", "α, ℓrr,V, β",
       "top three by median S_T are {α, ℓrr,V, β}")
def _(ctx):
    r = ctx.rank(ctx.summary("pressure", "veins"), 3)
    return " > ".join(PARAMETER_LABELS[n] for n in r), set(r) == {"alpha", "lrr_V", "beta"}


@claim("F6-6", "3.4 Fig. 6", "Venous pressure: K_V's indices vary over the veins",
       "K_V variable", "range of K_V's S_T over the veins above 0.05")
def _(ctx):
    s = ctx.summary("pressure", "veins")
    i = s.names.index("K_V")
    w = float(s.total_max[i] - s.total_min[i])
    return f"range {w:.3f}", w > 0.05


@claim("F6-7", "3.4 Fig. 6", "Venous CS is almost completely determined by K_V",
       "K_V dominates", "median first-order S(K_V) at least 0.8")
def _(ctx):
    s = ctx.summary("cs", "veins")
    f = float(s.first_median[s.names.index("K_V")])
    return f"S(K_V) = {f:.2f}; ranking " + " > ".join(
        PARAMETER_LABELS[n] for n in ctx.rank(s, 3)), f >= 0.8


@claim("F7-1", "3.4 Fig. 7", "All four wave types, arteries and veins, are most sensitive to "
       "α", "α first", "α has the largest median S_T in all 8 panels")
def _(ctx):
    tops = [ctx.rank(ctx.summary(w, k), 1)[0] for k in ("arteries", "veins")
            for w in ("fcw", "fdw", "bcw", "bdw")]
    n = sum(t == "alpha" for t in tops)
    return f"α first in {n}/8 (others: {_lab(sorted(set(tops) - {'alpha'}))})", n == 8


@claim("F7-2", "3.4 Fig. 7", "FCW: ℓrr,A (arteries) / ℓrr,V (veins) second, then β",
       "α > ℓrr,A|V > β", "second and third by median S_T")
def _(ctx):
    ra = ctx.rank(ctx.summary("fcw", "arteries"), 3)
    rv = ctx.rank(ctx.summary("fcw", "veins"), 3)
    ok = ra[1:3] == ["lrr_A", "beta"] and rv[1:3] == ["lrr_V", "beta"]
    return (f"arteries {' > '.join(PARAMETER_LABELS[n] for n in ra)}; veins "
            f"{' > '.join(PARAMETER_LABELS[n] for n in rv)}"), ok


@claim("F7-3", "3.4 Fig. 7", "r_min has some influence on all four; the stiffnesses are less "
       "influential", "r_min > stiffnesses", "median S_T of r_min above those of K_A, K_ST, "
       "K_V in all 8 panels")
def _(ctx):
    n = 0
    for k in ("arteries", "veins"):
        for w in ("fcw", "fdw", "bcw", "bdw"):
            s = ctx.summary(w, k)
            n += ctx.st(s, "r_min") > max(ctx.st(s, x) for x in STIFFNESS)
    return f"{n}/8 panels", n == 8


# --------------------------------------------------------------------------- 3.5, Fig. 8

_ART, _VEN, _A, _B = 0, 1, 0, 1


def _tree_and_range(ctx: Context, a: np.ndarray, fmt: str = "{:.3g}") -> tuple[float, str]:
    """Value in the Fig.-8 tree and the display 'x [lo–hi over the 8 trees]'."""
    x = float(a[ctx.tree])
    return x, f"{fmt.format(x)} [{_rng(float(a.min()), float(a.max()), fmt)}]"


@claim("F8-1", "3.5 Fig. 8", "Arterial mean pressure similar in α and β pathways; venous β "
       "slightly lower at the smallest veins", "p_α ≈ p_β (art.), p_β < p_α (small veins)",
       "arterial profiles within 10 % of each other on average along the pathway; venous "
       "point 0 β below α")
def _(ctx):
    pa, pb = ctx.distal("distal_pressure", _ART, _A), ctx.distal("distal_pressure", _ART, _B)
    rel = (np.abs(pa - pb) / pa)[ctx.tree]
    va, vb = (ctx.distal("distal_pressure", _VEN, p)[ctx.tree, 0] for p in (_A, _B))
    return (f"art. diff mean {100 * rel.mean():.1f} % (max {100 * rel.max():.0f} %); small "
            f"veins β {vb:.2f} vs α {va:.2f} mmHg"), rel.mean() < 0.10 and vb < va


@claim("F8-2", "3.5 Fig. 8", "Arterial pressure uncertainty larger than venous; venous "
       "uncertainty decreases toward the proximal veins", "sd art. > ven., falling",
       "mean sd along the arterial profile above the venous; venous sd at the root below "
       "that at the smallest veins (both pathways)")
def _(ctx):
    sa = ctx.distal("distal_pressure", _ART, _A, "s")[ctx.tree].mean()
    sv = [ctx.distal("distal_pressure", _VEN, p, "s")[ctx.tree] for p in (_A, _B)]
    ok = sa > max(x.mean() for x in sv) and all(x[-1] < x[0] for x in sv)
    return (f"art. {sa:.3g}, ven. {sv[0].mean():.3g} mmHg; ven. α {sv[0][0]:.2g}→"
            f"{sv[0][-1]:.2g}"), ok


@claim("D-3", "4 (Fig. 8)", "Pressure sd at the start of the arterial structured tree",
       "20–25 mmHg", "sd of the tree-root mean pressure, range over the 8 trees and both "
       "pathways, inside 20–25 ± 10 %", explained="root-sd")
def _(ctx):
    s = ctx.s("distal_pressure")[:, _ART, :, 0]
    return _rng(s.min(), s.max(), "{:.1f}") + " mmHg", _in_range(s.min(), s.max(), 20, 25)


@claim("F8-3", "3.5 Fig. 8", "Mean flow at the capillary end: α on the order of 1e-5, β 1e-4",
       "α ~1e-5, β ~1e-4 mL/s", "the capillary-end mean flow has the exponent −5 (α) and −4 "
       "(β) in scientific notation")
def _(ctx):
    a, sa = _tree_and_range(ctx, ctx.distal("distal_flow", _ART, _A)[:, -1], "{:.2g}")
    b, sb = _tree_and_range(ctx, ctx.distal("distal_flow", _ART, _B)[:, -1], "{:.2g}")
    ok = math.floor(math.log10(a)) == -5 and math.floor(math.log10(b)) == -4
    return f"α {sa}, β {sb} mL/s", ok


@claim("F8-4", "3.5 Fig. 8", "Flow sd from about 2 mL/s at the largest branches to about "
       "4e-4 at the smallest", "2 → 4e-4 mL/s", "arterial α sd at the root within 15 % of 2 "
       "and at the capillary end within half a decade of 4e-4")
def _(ctx):
    s = ctx.distal("distal_flow", _ART, _A, "s")
    r, sr = _tree_and_range(ctx, s[:, 0], "{:.2g}")
    c, sc = _tree_and_range(ctx, s[:, -1], "{:.2g}")
    return f"{sr} → {sc} mL/s", abs(r - 2) <= 0.3 and abs(math.log10(c / 4e-4)) <= 0.5


@claim("F8-5", "3.5 Fig. 8", "Flow CoV ≈ 0 at the largest branches and ≈ 2 at the smallest",
       "0 → 2", "arterial α CoV below 0.1 at the root and within 15 % of 2 at the capillary end")
def _(ctx):
    cv = ctx.cov("distal_flow", _ART, _A)
    r, sr = _tree_and_range(ctx, cv[:, 0], "{:.2g}")
    c, sc = _tree_and_range(ctx, cv[:, -1], "{:.2g}")
    return f"{sr} → {sc}", r < 0.1 and abs(c - 2) <= 0.3


@claim("F8-6", "3.5 Fig. 8", "Flow uncertainty in the β pathway slightly larger than in α",
       "sd β > α", "capillary-end flow sd, β above α (the paper's \"uncertainty\" is the sd; "
       "the CoV is shown too)")
def _(ctx):
    a = ctx.distal("distal_flow", _ART, _A, "s")[ctx.tree, -1]
    b = ctx.distal("distal_flow", _ART, _B, "s")[ctx.tree, -1]
    ca = ctx.cov("distal_flow", _ART, _A)[ctx.tree, -1]
    cb = ctx.cov("distal_flow", _ART, _B)[ctx.tree, -1]
    return f"sd β {b:.2g} vs α {a:.2g} mL/s (CoV {cb:.2f} vs {ca:.2f})", b > a


@claim("F8-7", "3.5 Fig. 8", "WSS: slight rise near the capillaries in α, a more drastic one "
       "in β", "β rise > α rise", "capillary/root mean WSS ratio above 1 in α and larger in β")
def _(ctx):
    ra = ctx.distal("distal_wss", _ART, _A)[ctx.tree]
    rb = ctx.distal("distal_wss", _ART, _B)[ctx.tree]
    a, b = ra[-1] / ra[0], rb[-1] / rb[0]
    return f"α ×{a:.2g}, β ×{b:.2g}", 1 < a < b


@claim("F8-8", "3.5 Fig. 8", "WSS CoV about 1.8 at the smallest branches and 0.05 at the "
       "proximal ends", "1.8 / 0.05", "arterial α CoV within 15 % of 1.8 at the capillary "
       "end, and below 0.1 at the root")
def _(ctx):
    cv = ctx.cov("distal_wss", _ART, _A)
    c, sc = _tree_and_range(ctx, cv[:, -1], "{:.2g}")
    r, sr = _tree_and_range(ctx, cv[:, 0], "{:.2g}")
    return f"capillaries {sc}, root {sr}", abs(c - 1.8) <= 0.27 and r < 0.1


@claim("F8-9", "3.5 Fig. 8", "Mean WSS at the capillaries, α pathway", "≈15 dyn/cm²",
       "RIA-D1 within 15 % of 15")
def _(ctx):
    a, s = _tree_and_range(ctx, ctx.distal("distal_wss", _ART, _A)[:, -1], "{:.1f}")
    return s + " dyn/cm²", abs(a - 15) <= 0.15 * 15


@claim("F8-10", "3.5 Fig. 8", "Mean WSS at the capillaries, β pathway", "60–65 dyn/cm²",
       "RIA-D1 inside 60–65 ± 10 %")
def _(ctx):
    b, s = _tree_and_range(ctx, ctx.distal("distal_wss", _ART, _B)[:, -1], "{:.1f}")
    return s + " dyn/cm²", _in_range(b, b, 60, 65)


@claim("F8-11", "3.5 Fig. 8", "CS from 8 to 2 % in the arterial beds (reading: the prior "
       "means root → capillaries)", "8 → 2 %", "mean at root within 15 % of 8 and at the "
       "capillary end within 15 % of 2, RIA-D1, both pathways", explained="distal-cs")
def _(ctx):
    m = ctx.m("distal_cs")[ctx.tree, _ART]
    ok = all(abs(m[p, 0] - 8) <= 1.2 and abs(m[p, -1] - 2) <= 0.3 for p in (_A, _B))
    return f"α {m[0, 0]:.2g} → {m[0, -1]:.2g}, β {m[1, 0]:.2g} → {m[1, -1]:.2g} %", ok


@claim("F8-12", "3.5 Fig. 8", "CS from 4 to 1 % in the venous beds (reading: the prior means "
       "capillaries → vein root)", "4 → 1 %", "mean at the smallest veins within 15 % of 4 "
       "and at the root within 15 % of 1, RIA-D1, both pathways", explained="distal-cs")
def _(ctx):
    m = ctx.m("distal_cs")[ctx.tree, _VEN]
    ok = all(abs(m[p, 0] - 4) <= 0.6 and abs(m[p, -1] - 1) <= 0.15 for p in (_A, _B))
    return f"α {m[0, 0]:.2g} → {m[0, -1]:.2g}, β {m[1, 0]:.2g} → {m[1, -1]:.2g} %", ok


@claim("F8-13", "3.5 Fig. 8", "CS 8–2 % arterial, 4–1 % venous (reading: values that Fig. 8's "
       "mean ± 1 sd band covers at the pathway's ends)", "8–2 %, 4–1 %", "RIA-D1 α pathway: "
       "each of the four numbers inside the band (mean − sd to mean + sd, widened by 15 %) "
       "at its end: arterial root 8, arterial capillaries 2, venous capillaries 4, vein root 1")
def _(ctx):
    m, s = ctx.m("distal_cs")[ctx.tree, :, _A], ctx.s("distal_cs")[ctx.tree, :, _A]
    ends = ((_ART, 0, 8.0), (_ART, -1, 2.0), (_VEN, 0, 4.0), (_VEN, -1, 1.0))
    cells, ok = [], True
    for side, k, x in ends:
        lo, hi = m[side, k] - s[side, k], m[side, k] + s[side, k]
        cells.append(f"{lo:.2g}–{hi:.2g}")
        ok &= 0.85 * lo <= x <= 1.15 * hi
    return ("band: art. root " + cells[0] + ", capillaries " + cells[1] + "; ven. capillaries "
            + cells[2] + ", root " + cells[3] + " %"), ok


@claim("F8-14", "3.5 Fig. 8", "CS continuous across the capillaries in α; β drops from the "
       "arterial to the venous side", "α continuous, β drops", "|venous − arterial| mean CS "
       "at the capillaries below 15 % in α; β venous below arterial by more than α's gap")
def _(ctx):
    m = ctx.m("distal_cs")[ctx.tree]
    ga = (m[_VEN, _A, 0] - m[_ART, _A, -1]) / m[_ART, _A, -1]
    gb = (m[_VEN, _B, 0] - m[_ART, _B, -1]) / m[_ART, _B, -1]
    return f"α {100 * ga:+.0f} %, β {100 * gb:+.0f} %", abs(ga) < 0.15 and gb < min(ga, 0)


@claim("F8-15", "3.5 Fig. 8", "Arterial CS CoV rises from about 60 % to 70 % as radii "
       "decrease", "60 → 70 %", "RIA-D1 α: root CoV and capillary-end CoV within 15 % of "
       "0.6 and 0.7, and rising")
def _(ctx):
    cv = ctx.cov("distal_cs", _ART, _A)[ctx.tree]
    ok = abs(cv[0] - 0.6) <= 0.09 and abs(cv[-1] - 0.7) <= 0.105 and cv[-1] > cv[0]
    return f"{100 * cv[0]:.0f} → {100 * cv[-1]:.0f} %", ok


@claim("F8-16", "3.5 Fig. 8", "Venous CS CoV about 60 % at the smallest veins, falling to "
       "about 20 % at the proximal veins", "60 → 20 %", "RIA-D1 α: within 15 % of 0.6 at "
       "point 0 and of 0.2 at the root")
def _(ctx):
    cv = ctx.cov("distal_cs", _VEN, _A)[ctx.tree]
    ok = abs(cv[0] - 0.6) <= 0.09 and abs(cv[-1] - 0.2) <= 0.03
    return f"{100 * cv[0]:.0f} → {100 * cv[-1]:.0f} %", ok


# --------------------------------------------------------------------------- 3.6, Fig. 9


_PATHS = (("arterial", "alpha"), ("arterial", "beta"), ("venous", "alpha"), ("venous", "beta"))


@claim("F9-1", "3.6 Fig. 9", "Little variability of the pressure indices over the 8 trees",
       "small whiskers", "largest S_T range over the trees below 0.05, all four pathways")
def _(ctx):
    w = max(float(np.max(ctx.dsummary("distal_pressure", *p).total_max
                         - ctx.dsummary("distal_pressure", *p).total_min)) for p in _PATHS)
    return f"largest range {w:.3f}", w < 0.05


@claim("F9-2", "3.6 Fig. 9", "Distal pressure: α the largest S_T; β and r_min also "
       "influential; stiffnesses minimal", "α > β, r_min; K small", "in all four pathways: α "
       "first, β and r_min in the top four, every stiffness S_T below 0.05")
def _(ctx):
    n, ks = 0, 0.0
    for p in _PATHS:
        s = ctx.dsummary("distal_pressure", *p)
        r = ctx.rank(s, 4)
        n += r[0] == "alpha" and {"beta", "r_min"} <= set(r)
        ks = max(ks, *(ctx.st(s, k) for k in STIFFNESS))
    return f"{n}/4 pathways; largest stiffness S_T {ks:.2g}", n == 4 and ks < 0.05


@claim("F9-3", "3.6 Fig. 9", "Venous trees: larger pressure sensitivity to ℓrr,V",
       "S_T(ℓrr,V) ven. > art.", "median S_T of ℓrr,V, venous above arterial, both pathways")
def _(ctx):
    v = [ctx.st(ctx.dsummary("distal_pressure", "venous", p), "lrr_V") for p in ("alpha",
                                                                                  "beta")]
    a = [ctx.st(ctx.dsummary("distal_pressure", "arterial", p), "lrr_V") for p in ("alpha",
                                                                                   "beta")]
    return f"ven. {v[0]:.2f}/{v[1]:.2f} vs art. {a[0]:.2f}/{a[1]:.2f}", min(v) > max(a)


@claim("F9-4", "3.6 Fig. 9", "Distal flow: α and r_min the largest; with β nearly all the "
       "sensitivity", "α, r_min (+β)", "in all four pathways the top two are {α, r_min} and "
       "α, r_min, β hold at least 90 % of the summed median S_T")
def _(ctx):
    n = 0
    for p in _PATHS:
        s = ctx.dsummary("distal_flow", *p)
        share = sum(ctx.st(s, k) for k in ("alpha", "r_min", "beta")) / float(
            np.sum(s.total_median))
        n += set(ctx.rank(s, 2)) == {"alpha", "r_min"} and share >= 0.9
    return f"{n}/4 pathways", n == 4


@claim("F9-5", "3.6 Fig. 9", "Distal flow: S_i ≈ S_Ti", "S_i ≈ S_Ti", "median S_T − S_i below "
       "0.05 for every parameter, all four pathways")
def _(ctx):
    d = max(float(np.max(ctx.dsummary("distal_flow", *p).total_median
                         - ctx.dsummary("distal_flow", *p).first_median)) for p in _PATHS)
    return f"largest S_T − S_i {d:.3f}", d < 0.05


@claim("F9-6", "3.6 Fig. 9", "Distal WSS: α the most influential; β pathway more sensitive to "
       "β", "α first; β(β) > β(α)", "α first in all four pathways; S_T(β) in each β pathway "
       "above that in the α pathway of the same side")
def _(ctx):
    n = sum(ctx.rank(ctx.dsummary("distal_wss", *p), 1)[0] == "alpha" for p in _PATHS)
    more = all(ctx.st(ctx.dsummary("distal_wss", side, "beta"), "beta")
               > ctx.st(ctx.dsummary("distal_wss", side, "alpha"), "beta")
               for side in ("arterial", "venous"))
    return f"α first {n}/4; β pathway more β-sensitive: {'yes' if more else 'no'}", (
        n == 4 and more)


@claim("F9-7", "3.6 Fig. 9", "Arterial CS, α pathway: α, ℓrr,A, β, ℓrr,V, K_V in order of S_T",
       "α > ℓrr,A > β > ℓrr,V > K_V", "the top five by median generalized S_T, as a set, "
       "with α first")
def _(ctx):
    r = ctx.rank(ctx.dsummary("distal_cs", "arterial", "alpha"), 5)
    ok = r[0] == "alpha" and set(r) == {"alpha", "lrr_A", "beta", "lrr_V", "K_V"}
    return " > ".join(PARAMETER_LABELS[n] for n in r), ok


@claim("F9-8", "3.6 Fig. 9", "Venous CS: K_V has the largest S_i and S_T (generalized "
       "indices along the pathway)", "K_V first", "K_V first by median S_T and by median S_i, "
       "both venous pathways", explained="distal-cs-index")
def _(ctx):
    out, ok = [], True
    for p in ("alpha", "beta"):
        s = ctx.dsummary("distal_cs", "venous", p)
        r, rf = s.ranking()[0], s.ranking("first")[0]
        out.append(f"{'α' if p == 'alpha' else 'β'}: {PARAMETER_LABELS[r]}/"
                   f"{PARAMETER_LABELS[rf]}")
        ok &= r == "K_V" and rf == "K_V"
    return "first (S_T/S_i) " + ", ".join(out), ok


@claim("F9-9", "3.6 Fig. 9", "Venous CS: K_V has the largest S_i and S_T (the paper's "
       "pointwise indices at the last profile point, numerics §10, Q22b)", "K_V first",
       "K_V first by median S_T and by median S_i at the vein root, both venous pathways")
def _(ctx):
    out, ok = [], True
    for p in ("alpha", "beta"):
        s = ctx.pointwise_summary("venous", p)
        r, rf = s.ranking()[0], s.ranking("first")[0]
        out.append(f"{'α' if p == 'alpha' else 'β'}: {PARAMETER_LABELS[r]}/"
                   f"{PARAMETER_LABELS[rf]}")
        ok &= r == "K_V" and rf == "K_V"
    return "first (S_T/S_i) " + ", ".join(out), ok


@claim("F9-10", "3.6 Fig. 9", "Venous CS indices vary more over the trees than arterial",
       "ven. more variable", "mean over parameters of the S_T range, venous above arterial "
       "(α pathway)")
def _(ctx):
    a = ctx.dsummary("distal_cs", "arterial", "alpha")
    v = ctx.dsummary("distal_cs", "venous", "alpha")
    wa, wv = float(np.mean(a.total_max - a.total_min)), float(np.mean(v.total_max
                                                                      - v.total_min))
    return f"ven. {wv:.3f} vs art. {wa:.3f}", wv > wa


# --------------------------------------------------------------------------- evaluation


def evaluate(surrogate, fig2: Mapping | None = None, network=None) -> list[dict[str, Any]]:
    """Every claim for one surrogate: id, ours and ok (before verdicts)."""
    ctx = Context(surrogate, fig2, network)
    out = []
    for c in CLAIMS:
        ours, ok = c.evaluate(ctx)
        out.append({"id": c.id, "ours": ours, "ok": bool(ok)})
    return out


def comparison(surrogates: Mapping[str, Any], fig2: Mapping[str, Mapping | None] | None = None,
               network=None) -> list[dict[str, Any]]:
    """The comparison table's rows: every claim with ours and the verdict per preset.

    Parameters
    ----------
    surrogates : mapping preset -> Surrogate
        'reference' and/or 'corrected' (the paper-study surrogates).
    fig2 : mapping preset -> Fig. 2 errors, optional
        ``errors[degree][n][quantity][vessel]`` (the shipped ``fig2_errors.json``).

    Returns
    -------
    list of dict
        ``id, section, claim, paper, tolerance`` and per preset ``<preset>`` (ours) and
        ``<preset>_verdict``.
    """
    fig2 = fig2 or {}
    results = {p: evaluate(s, fig2.get(p), network) for p, s in surrogates.items()}
    rows = []
    for i, c in enumerate(CLAIMS):
        row = {"id": c.id, "section": c.section, "claim": c.claim, "paper": c.paper,
               "tolerance": c.tolerance}
        for p, res in results.items():
            r = res[i]
            ref_ok = p != "reference" and "reference" in results and \
                results["reference"][i]["ok"]
            if r["ok"]:
                verdict = REPRODUCED
            elif ref_ok:  # the published numerics reproduce it: a fix moves it
                verdict = f"{EXPLAINED} (fixes)"
            elif c.explained:
                verdict = f"{EXPLAINED} ({c.explained})"
            else:
                verdict = OPEN
            row[p] = r["ours"]
            row[f"{p}_verdict"] = verdict
        rows.append(row)
    return rows


def verdict_counts(rows, preset: str) -> dict[str, int]:
    counts = {REPRODUCED: 0, EXPLAINED: 0, OPEN: 0}
    for r in rows:
        v = r[f"{preset}_verdict"]
        counts[next(k for k in counts if v.startswith(k))] += 1
    return counts


def comparison_tables(rows: list[dict[str, Any]], presets: list[str]) -> tuple[str, str]:
    """Markdown and CSV of :func:`comparison`'s rows."""
    import csv
    import io as _io

    def esc(s: str) -> str:
        return str(s).replace("|", "\\|")

    lines = [
        "<!-- generated by `python -m model study --compare` from the shipped paper-study "
        "surrogates (model/uq/claims.py); tests/uq/test_comparison.py checks it is current -->",
        "# The paper's Results, claim by claim",
        "",
        "Every quantitative statement of Colebank & Chesler's Results (sections 3.1-3.6) and "
        "the Discussion's numbers about the same figures, beside ours from the shipped "
        "paper-study surrogates (1900 + 100 runs, degree-4 OLS, "
        "`assets/surrogates/paper-PRESET`). Tolerances and verdicts are defined in "
        "`model/uq/claims.py`; *explained* differences link to "
        "[differences.md](differences.md) (by section) or, for `corrected`, to the fixes in "
        "[attribution.md](attribution.md).",
        "",
    ]
    for p in presets:
        c = verdict_counts(rows, p)
        lines.append(f"**{p}**: " + ", ".join(f"{n} {k}" for k, n in c.items())
                     + f" (of {len(rows)}).  ")
    lines += ["", "| id | section | claim | paper | tolerance | "
              + " | ".join(f"{p} | verdict" for p in presets) + " |",
              "|---|---|---|---|---|" + "---|---|" * len(presets)]
    for r in rows:
        cells = [r["id"], r["section"], r["claim"], r["paper"], r["tolerance"]]
        for p in presets:
            cells += [r[p], r[f"{p}_verdict"]]
        lines.append("| " + " | ".join(esc(c) for c in cells) + " |")
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["id", "section", "claim", "paper", "tolerance"]
               + [x for p in presets for x in (p, f"{p}_verdict")])
    for r in rows:
        w.writerow([r["id"], r["section"], r["claim"], r["paper"], r["tolerance"]]
                   + [r[x] for p in presets for x in (p, f"{p}_verdict")])
    return "\n".join(lines) + "\n", buf.getvalue()
