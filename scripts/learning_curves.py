"""Learning curves of the shipped surrogates: held-out test error against training size.

    .venv/bin/python scripts/learning_curves.py --preset corrected [--sizes 512 1024 2048 4096]
        [--methods paper_ols4 accurate_no_output_transform accurate] [--shipped]

Fits, on the first N runs of the training store (a scrambled-Sobol' design, so every prefix
of a power of two is a balanced design), (1) the paper's method (total-degree-4 Legendre OLS,
no transforms), (2) the accurate method without its output transforms and (3) the accurate
method as shipped, and measures each on the whole test store: (a) = sqrt(1 - R^2) per output
group. Writes (adds to) ``docs/surrogates/learning_curves-PRESET.json`` and its ``.png``. Not a test: the
test store is used here for reporting only, never to choose anything.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model.uq.accurate import build_accurate, holdout_report  # noqa: E402
from model.uq.ensemble import load_ensemble  # noqa: E402
from model.uq.surrogate import build_surrogate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="corrected")
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024, 2048, 4096])
    ap.add_argument("--methods", nargs="+", default=["paper_ols4", "accurate_no_output_transform",
                                                      "accurate"])
    ap.add_argument("--shipped", action="store_true",
                    help="add the shipped surrogate's own test report as the accurate method's "
                         "point at the full training size")
    args = ap.parse_args()
    X, rec, _ = load_ensemble(ROOT / "runs" / f"acc-{args.preset}-train", "training")
    Xt, rect, idt = load_ensemble(ROOT / "runs" / f"acc-{args.preset}-test", "training")
    dest = ROOT / "docs" / "surrogates"
    path = dest / f"learning_curves-{args.preset}.json"
    out: dict = {"preset": args.preset, "n_test": int(len(Xt)), "curves": {}}
    if path.exists():  # add to the curves already measured
        out = json.loads(path.read_text())
    for method in args.methods:
        curve = out["curves"].get(method, {})
        for n in args.sizes:
            if n > len(X):
                continue
            t0 = time.perf_counter()
            sub = {k: v[:n] for k, v in rec.items()}
            if method == "paper_ols4":
                sur = build_surrogate(X[:n], sub, 4)
            elif method == "accurate_no_output_transform":
                sur = build_accurate(X[:n], sub, output_transforms={})
            else:
                sur = build_accurate(X[:n], sub)
            report = holdout_report(sur, Xt, rect, idt)
            curve[str(n)] = {"a": {g: m["a"] for g, m in report["groups"].items()},
                             "b": {g: m["b"] for g, m in report["groups"].items()},
                             "mpap_worst": report["mpap"]["worst_relative"],
                             "fit_s": round(time.perf_counter() - t0, 1)}
            print(method, n, {g: round(v, 3) for g, v in curve[str(n)]["a"].items()},
                  f"mPAP worst {100 * curve[str(n)]['mpap_worst']:.1f} %", flush=True)
        out["curves"][method] = curve
    if args.shipped:  # the shipped surrogate is the accurate method on the whole store
        from model.uq.surrogate import load_surrogate

        meta = load_surrogate(args.preset).metadata
        out["curves"].setdefault("accurate", {})[str(meta["n_train"])] = {
            "a": {g: m["a"] for g, m in meta["test"]["groups"].items()},
            "b": {g: m["b"] for g, m in meta["test"]["groups"].items()},
            "mpap_worst": meta["test"]["mpap"]["worst_relative"],
            "fit_s": meta["build"]["timings_s"]["fit_s"]}
    dest.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    _plot(out, dest / f"learning_curves-{args.preset}.png")
    return 0


def _plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(next(iter(next(iter(out["curves"].values())).values()))["a"])
    fig, axes = plt.subplots(3, 4, figsize=(14, 9), sharex=True)
    styles = {"paper_ols4": ("#888888", "s--"), "accurate_no_output_transform": ("#E69F00", "^-"),
              "accurate": ("#0072B2", "o-")}
    for ax, g in zip(axes.ravel(), groups, strict=False):
        for method, curve in out["curves"].items():
            n = sorted(int(k) for k in curve)
            color, style = styles.get(method, ("k", "o-"))
            ax.plot(n, [curve[str(k)]["a"][g] for k in n], style, color=color, label=method)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_title(g)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("training runs")
    for ax in axes[:, 0]:
        ax.set_ylabel("(a) = sqrt(1 - R²) on the test set")
    fig.suptitle(f"Held-out test error ({out['n_test']} runs), {out['preset']} preset")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    raise SystemExit(main())
