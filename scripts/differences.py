"""The computations behind docs/study/differences.md (the paper's open differences).

    .venv/bin/python scripts/differences.py [--store runs/acc-reference-train]
        [--attribution docs/study/attribution.npz] [--output docs/study/differences.json]

Reads the shipped paper-study surrogates, the 4096-run training ensemble of the accurate
``reference`` surrogate (solver records, an independent Monte-Carlo check of the surrogates'
moments; not shipped: ``python -m model surrogate build --preset reference`` makes it) and the
attribution runs (``scripts/attribution.py``), and writes every number the document quotes to
``differences.json``. Nothing here is a test; the document's conclusions cite these numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model import io  # noqa: E402
from model.params import bounds as prior_bounds  # noqa: E402
from model.uq.pce import fit_pce  # noqa: E402
from model.uq.surrogate import load_surrogate  # noqa: E402

MID, ART, VEN, A, B = 1, 0, 1, 0, 1


def _r(a, d=4):
    return [round(float(np.min(a)), d), round(float(np.max(a)), d)]


def cs_sd(surs, X, rec, net) -> dict:
    vein = np.asarray(net.is_vein, dtype=bool)
    out: dict = {}
    for p, s in surs.items():
        m, sd = np.asarray(s.mean["cs"])[:, MID], np.asarray(s.sd["cs"])[:, MID]
        out[p] = {
            "surrogate_mean_art": _r(m[~vein]), "surrogate_mean_ven": _r(m[vein]),
            "surrogate_sd_art": _r(sd[~vein]), "surrogate_sd_ven": _r(sd[vein]),
            "ratio_to_paper_art": _r(sd[~vein] / 0.25, 2),
            "ratio_to_paper_ven": [round(float(sd[vein].min() / 0.02), 2),
                                   round(float(sd[vein].max() / 0.03), 2)],
            # candidate readings of the paper's "sd"
            "H_fraction_variance_times_100": {
                "art": _r(np.sqrt(100 * (sd[~vein] / 100) ** 2)),
                "ven": _r(np.sqrt(100 * (sd[vein] / 100) ** 2))},
            "H_sd_over_vessels_of_mean": {"art": round(float(np.std(m[~vein], ddof=1)), 4),
                                          "ven": round(float(np.std(m[vein], ddof=1)), 4)},
            "H_cov": {"art": _r(sd[~vein] / m[~vein]), "ven": _r(sd[vein] / m[vein])},
            "H_variance_in_percent2": {"art": _r(sd[~vein] ** 2), "ven": _r(sd[vein] ** 2)},
        }
    if X is not None:
        cs = rec["cs"][:, :, MID].astype(float)
        out["monte_carlo_reference"] = {
            "n_runs": int(len(cs)),
            "mean_art": _r(cs[:, ~vein].mean(0)), "mean_ven": _r(cs[:, vein].mean(0)),
            "sd_art": _r(cs[:, ~vein].std(0, ddof=1)), "sd_ven": _r(cs[:, vein].std(0, ddof=1)),
            "sd_art_first_1900": _r(cs[:1900, ~vein].std(0, ddof=1)),
        }
        # how narrow would the alpha prior have to be to give sd 0.25 % (CS art ~ alpha)?
        names = list(prior_bounds())
        ia = names.index("alpha")
        lo, hi = prior_bounds()["alpha"]
        y = cs[:, ~vein].mean(1)
        slope = np.polyfit(X[:, ia], y, 1)[0]
        out["monte_carlo_reference"]["cs_art_slope_per_alpha"] = round(float(slope), 2)
        out["monte_carlo_reference"]["alpha_width_for_sd_0.25"] = round(
            float(0.25 * np.sqrt(12) / abs(slope)), 4)
        out["monte_carlo_reference"]["alpha_prior_width"] = round(hi - lo, 4)
    return out


def root_sd(surs, X, rec, trees) -> dict:
    out: dict = {}
    for p, s in surs.items():
        sd = np.asarray(s.sd["distal_pressure"])[:, ART]  # (8, 2, 50)
        t = trees.index("RIA_D1")
        out[p] = {"sd_root": _r(sd[:, :, 0], 2),
                  "sd_along_alpha_RIA_D1": [round(float(x), 2) for x in sd[t, A, ::7]],
                  "proximal_sd_terminal_arteries_time_range": None}
        ps = np.asarray(s.sd["pressure"])[:, MID]
        names = list(s.layout["pressure"]["coords"]["vessel"])
        term = [names.index(x) for x in trees]
        out[p]["proximal_sd_terminal_arteries_time_range"] = _r(ps[term], 2)
        out[p]["proximal_sd_terminal_arteries_time_mean"] = _r(ps[term].mean(-1), 2)
    if X is not None:
        dp = rec["distal_pressure"][:, :, ART, :, 0].astype(float)  # (n, 8, 2)
        out["monte_carlo_reference"] = {"sd_root": _r(dp.std(0, ddof=1), 2)}
        # the paper's micro PCEs: degree 3, OLS, 330 training runs (the published micro-PCE script)
        b = prior_bounds()
        names = list(b)
        rng = np.random.default_rng(16)
        sds = []
        for _ in range(20):
            idx = rng.choice(len(X), 330, replace=False)
            pce = fit_pce(X[idx], dp[idx].reshape(330, -1), b, 3, names=names)
            sds.append(np.sqrt(np.asarray(pce.variance)).reshape(8, 2))
        sds = np.asarray(sds)
        out["degree3_330_runs"] = {"sd_root_median": _r(np.median(sds, 0), 2),
                                   "sd_root_over_20_subsets": _r(sds, 2)}
    return out


def distal_cs(surs, trees, attribution) -> dict:
    t = trees.index("RIA_D1")
    paper = {"art": (8.0, 2.0), "ven": (4.0, 1.0)}
    out: dict = {}

    def readings(m, s):
        """(8|tree, side, pathway, point) mean and sd -> the four numbers of each reading
        (arterial first, second; venous first, second), alpha pathway."""
        ma, sa = m[ART, A], s[ART, A]
        mv, sv = m[VEN, A], s[VEN, A]
        return {
            "means root->cap, cap->root": (ma[0], ma[-1], mv[0], mv[-1]),
            "band extent max(m+sd), min(m-sd)": ((ma + sa).max(), (ma - sa).min(),
                                                 (mv + sv).max(), (mv - sv).min()),
            "upper band edge at the ends": (ma[0] + sa[0], ma[-1] + sa[-1], mv[0] + sv[0],
                                            mv[-1] + sv[-1]),
            "max(m+sd) to min(mean)": ((ma + sa).max(), ma.min(), (mv + sv).max(), mv.min()),
        }

    target = np.array([*paper["art"], *paper["ven"]])
    for p, s in surs.items():
        m, sd = np.asarray(s.mean["distal_cs"])[t], np.asarray(s.sd["distal_cs"])[t]
        res = {}
        for name, vals in readings(m, sd).items():
            v = np.array(vals, dtype=float)
            res[name] = {"values": [round(float(x), 2) for x in v],
                         "max_rel_error": round(float(np.max(np.abs(v - target) / target)), 3)}
        out[p] = res
    if attribution is not None:
        design, data = attribution
        for run in ("reference", "+Q19 tree stiffness (post)", "corrected",
                    "-Q19 tree stiffness (post)"):
            dcs = np.asarray(data[f"{run}/dcs"], dtype=float)  # (1+n, 2, 2, 50): RIA-D1
            ok = np.isfinite(dcs[1:]).all(axis=(1, 2, 3))
            mm = dcs[1:][ok].mean(0)
            ss = dcs[1:][ok].std(0, ddof=1)
            res = {}
            for name, vals in readings(mm, ss).items():
                v = np.array(vals, dtype=float)
                res[name] = {"values": [round(float(x), 2) for x in v],
                             "max_rel_error": round(float(np.max(np.abs(v - target) / target)),
                                                    3)}
            out[f"ensemble {run} (n={int(ok.sum())})"] = res
    return out


def alpha_wss(surs, X, rec, trees) -> dict:
    t = trees.index("RIA_D1")
    out: dict = {}
    for p, s in surs.items():
        m = np.asarray(s.mean["distal_wss"])[:, ART, A]
        q = np.asarray(s.mean["distal_flow"])[:, ART, A]
        out[p] = {"mean_cap_alpha_all_trees": _r(m[:, -1], 2),
                  "mean_cap_alpha_RIA_D1": round(float(m[t, -1]), 2),
                  "max_over_last_10_points": round(float(m[t, -10:].max()), 2),
                  "profile_last_10": [round(float(x), 2) for x in m[t, -10:]],
                  "flow_cap_alpha": float(f"{q[t, -1]:.3g}")}
    if X is not None:
        w = rec["distal_wss"][:, t, ART, A, -1].astype(float)
        out["monte_carlo_reference"] = {"mean": round(float(w.mean()), 2),
                                        "sd": round(float(w.std(ddof=1)), 2),
                                        "median": round(float(np.median(w)), 2),
                                        "cov": round(float(w.std(ddof=1) / w.mean()), 2)}
        rng = np.random.default_rng(16)
        b = prior_bounds()
        names = list(b)
        means, pce_means = [], []
        for _ in range(200):
            idx = rng.choice(len(X), 330, replace=False)
            means.append(w[idx].mean())
        for _ in range(20):
            idx = rng.choice(len(X), 330, replace=False)
            pce_means.append(float(fit_pce(X[idx], w[idx, None], b, 3, names=names).mean[0]))
        means, pce_means = np.asarray(means), np.asarray(pce_means)
        out["subsets_330"] = {
            "mc_mean_5_95": [round(float(x), 2) for x in np.quantile(means, [0.05, 0.95])],
            "degree3_pce_mean_range": _r(pce_means, 2),
            "fraction_of_mc_means_at_least_15": round(float(np.mean(means >= 15 * 0.85)), 3),
        }
        # sensitivity of the alpha-capillary WSS to the parameters: where is it 15?
        for name in ("alpha", "r_min"):
            j = names.index(name)
            edges = np.quantile(X[:, j], [0, 0.25, 0.5, 0.75, 1])
            out.setdefault("by_quartile", {})[name] = [
                round(float(w[(X[:, j] >= lo) & (X[:, j] <= hi)].mean()), 2)
                for lo, hi in zip(edges[:-1], edges[1:])]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, default=ROOT / "runs" / "acc-reference-train")
    ap.add_argument("--attribution", type=Path, default=ROOT / "docs" / "study" /
                    "attribution.npz")
    ap.add_argument("--output", type=Path, default=ROOT / "docs" / "study" /
                    "differences.json")
    args = ap.parse_args()
    net = io.load_network()
    surs = {p: load_surrogate(f"paper-{p}") for p in ("reference", "corrected")}
    trees = list(surs["reference"].layout["distal_cs"]["coords"]["tree"])
    X = rec = None
    if (args.store / "design.json").exists():
        from model.uq.ensemble import load_ensemble

        X, rec, _ = load_ensemble(args.store, "training",
                                  fields=["cs", "distal_pressure", "distal_wss"])
    attribution = None
    if args.attribution.exists():
        with np.load(args.attribution) as z:
            attribution = (json.loads(str(z["design"])),
                           {k: z[k] for k in z.files if k != "design"})
    result = {"store": str(args.store.name) if X is not None else None,
              "cs_sd": cs_sd(surs, X, rec, net),
              "root_sd": root_sd(surs, X, rec, trees),
              "distal_cs": distal_cs(surs, trees, attribution),
              "alpha_wss": alpha_wss(surs, X, rec, trees)}
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
