"""docs/study/comparison.md: every claim of the paper's Results, regenerated from the shipped
paper-study surrogates and compared with the committed file; the claims' numbers checked
against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from model import io
from model.uq import claims as C
from model.uq.study import load_fig2_errors, write_comparison
from model.uq.surrogate import load_surrogate

DOCS = io.PROJECT_ROOT / "docs" / "study"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("comparison")
    counts = write_comparison(out)
    return out, counts


def test_committed_comparison_is_current(regenerated):
    out, _ = regenerated
    for name in ("comparison.md", "comparison.csv"):
        assert (out / name).read_text() == (DOCS / name).read_text(), (
            f"docs/study/{name} is stale: run `python -m model study --compare`")


def test_every_claim_has_a_row_and_a_verdict_per_preset(regenerated):
    out, counts = regenerated
    rows = (out / "comparison.csv").read_text().splitlines()
    assert len(rows) == 1 + len(C.CLAIMS) >= 1 + 60
    assert len({c.id for c in C.CLAIMS}) == len(C.CLAIMS)
    for preset in ("reference", "corrected"):
        assert sum(counts[preset].values()) == len(C.CLAIMS)
    # the published numerics reproduce most claims; the corrected preset moves some
    assert counts["reference"][C.REPRODUCED] > counts["corrected"][C.REPRODUCED]
    # the old per-preset copies are gone (they went stale)
    assert not (DOCS / "reference" / "comparison.md").exists()
    assert not (DOCS / "corrected" / "comparison.md").exists()


@pytest.fixture(scope="module")
def ref():
    return load_surrogate("paper-reference")


def test_claim_values_match_independent_numbers(ref):
    net = io.load_network()
    vein = np.asarray(net.is_vein)
    rows = {r["id"]: r for r in C.evaluate(ref, load_fig2_errors("reference"), net)}
    cs = np.asarray(ref.mean["cs"])[:, 1]
    lo, hi = cs[~vein].min(), cs[~vein].max()
    assert rows["F3-3"]["ours"] == f"{lo:.3g}–{hi:.3g} %"
    assert rows["F3-3"]["ok"] == (lo >= 4.3 * 0.9 and hi <= 4.5 * 1.1)
    sd = np.asarray(ref.sd["cs"])[:, 1]
    # the proximal CS sd is about ten times the paper's 0.25 %: the claim must fail
    assert sd[~vein].min() > 2.0 and not rows["F3-4"]["ok"]
    # RPA carries more than LPA (mean over the cycle, mid-vessel)
    q = np.asarray(ref.mean["flow"])[:, 1].mean(axis=-1)
    names = list(net.names)
    assert rows["F4-3"]["ok"] == (q[names.index("RPA")] > q[names.index("LPA")])
    # venous CS: K_V dominates by the paper's pointwise convention (numerics §10, Q22b)
    first, total = ref.sobol("distal_cs", side="venous", pathway="alpha")
    med = np.median(np.asarray(total)[:, :, -1], axis=1)
    assert rows["F9-9"]["ok"] == (ref.names[int(np.argmax(med))] == "K_V")


def test_verdicts_follow_the_rules(ref):
    net = io.load_network()
    fig2 = {"reference": load_fig2_errors("reference"), "corrected": None}
    rows = C.comparison({"reference": ref, "corrected": ref}, fig2, net)
    by = {r["id"]: r for r in rows}
    for r in rows:
        v = r["reference_verdict"]
        assert v == C.REPRODUCED or v.startswith((C.EXPLAINED, C.OPEN))
    # without Fig. 2 data a Fig. 2 claim cannot be reproduced; the reference's success
    # explains the same surrogate's "difference" as a fix
    assert by["F2-2"]["corrected"] == "no Fig. 2 data"
    assert by["F2-2"]["corrected_verdict"] == f"{C.EXPLAINED} (fixes)"
    assert by["F3-4"]["reference_verdict"] == f"{C.EXPLAINED} (cs-sd)"
