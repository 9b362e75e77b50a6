"""Drop a shipped direct surrogate's POD modes below a tenth of its own leave-one-out error.

``surrogate build`` truncates each group's POD modes at ``POD_FRACTION`` times its modal
leave-one-out error (model.uq.accurate.build_accurate's ``pod_fraction``): the dropped modes
add at most 0.5 % to its squared error, nothing the regression could resolve, and shrink the
file. The eight-input direct surrogates were built before that rule; this applies it to
their stored fits, with each mode's prior variance (the sum of its squared non-constant PCE
coefficients, the fitted share of its training variance) standing in for the training
runs' modal energy, then re-measures the result on the same held-out test store and prior
sweep, and writes it in place (metadata: ``truncated``).

    python scripts/truncate_direct.py NAME TEST_STORE
"""

from __future__ import annotations

import sys

import numpy as np

from model.uq.accurate import POD_FRACTION, holdout_report, prior_sweep
from model.uq.ensemble import load_ensemble
from model.uq.surrogate import Surrogate, _Group, load_surrogate, surrogate_dir


def truncate(sur: Surrogate) -> tuple[Surrogate, dict[str, tuple[int, int]]]:
    const = np.flatnonzero(~sur._alpha.any(axis=1))[0]
    groups, kept = {}, {}
    for name, g in sur._groups.items():
        sel = sur.metadata["selection"][name]
        loo, tol = float(sel["loo_relative_rms_modal"]), float(sel["pod_relative_rms"])
        var = np.sum(np.delete(g.coef, const, axis=0) ** 2, axis=0)  # (r,)
        r = var.size
        pod_used = POD_FRACTION * loo
        if pod_used > max(tol, 1e-2) and r > 1:
            total = float(var.sum()) / max(1.0 - tol**2, 1e-12)  # fitted + POD residual
            left = total - np.cumsum(var)
            r = min(int(np.searchsorted(-left, -(pod_used**2) * total) + 1), r)
        kept[name] = (int(g.modes.shape[0]), r)
        groups[name] = _Group(offset=g.offset, modes=g.modes[:r], coef=g.coef[:, :r],
                              transform=g.transform, error=g.error)
    meta = dict(sur.metadata)
    meta["truncated"] = {"rule": f"POD modes below {POD_FRACTION} x the group's leave-one-out "
                                 "error dropped after the fit (scripts/truncate_direct.py)",
                         "modes": {k: list(v) for k, v in kept.items()}}
    out = Surrogate(sur._alpha, sur.bounds, groups, sur.layout, meta,
                    input_maps=sur.input_maps, statistics=sur._sampled_stats)
    out._generalized_cache = dict(sur._generalized_cache)
    return out, kept


def main() -> None:
    name, test_store = sys.argv[1], sys.argv[2]
    path = surrogate_dir(name)
    sur = load_surrogate(path, fidelity="direct")
    before = sur.metadata["test"]
    out, kept = truncate(sur)
    out.save(path)
    out = load_surrogate(path, fidelity="direct")  # what ships is what is measured
    Xt, rect, idt = load_ensemble(test_store, "training")
    report = holdout_report(out, Xt, rect, idt)
    out.metadata["test"] = report
    out.metadata["prior_sweep"] = prior_sweep(out)
    for g, (r0, r1) in kept.items():
        print(f"{g}: {r0} -> {r1} modes; (a) {before['groups'][g]['a']:.4f} -> "
              f"{report['groups'][g]['a']:.4f}")
    out.save(path)


if __name__ == "__main__":
    main()
