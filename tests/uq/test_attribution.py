"""The fix-by-fix attribution (model.uq.attribution, scripts/attribution.py): the fixes are
exactly the presets' differences, and the committed table is what the shipped runs give."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from model import io
from model.settings import preset
from model.uq import attribution as A

DOCS = io.PROJECT_ROOT / "docs" / "study"


def test_the_fixes_are_the_presets_differences():
    ref, cor = preset("reference"), preset("corrected")
    all_on = ref.replace(**{k: v for s, _ in A.FIXES.values() for k, v in s.items()})
    assert all_on == cor
    runs = A.variants()
    names = [n for n, _, _ in runs]
    assert names[:2] == ["reference", "corrected"] and len(names) == 2 + 2 * len(A.FIXES)
    by = {n: (s, solve_as) for n, s, solve_as in runs}
    for fix, (settings, post_only) in A.FIXES.items():
        on, base_on = by[f"+{fix}"]
        off, base_off = by[f"-{fix}"]
        # one fix differs from the base preset, all of its settings and nothing else
        assert {k for k, v in on.as_dict().items() if v != ref.as_dict()[k]} == set(settings)
        assert {k for k, v in off.as_dict().items() if v != cor.as_dict()[k]} == set(settings)
        assert (base_on, base_off) == (("reference", "corrected") if post_only else (None, None))


def test_headline_of_a_failed_run_is_nan():
    out = A.headline(None)
    assert out["p_mpa"].shape == (128,) and np.isnan(out["p_mpa"]).all()


@pytest.mark.skipif(not (DOCS / "attribution.npz").exists(), reason="no shipped attribution")
def test_committed_attribution_table_is_what_the_shipped_runs_give(tmp_path):
    (tmp_path / "attribution.npz").write_bytes((DOCS / "attribution.npz").read_bytes())
    done = subprocess.run([sys.executable, str(io.PROJECT_ROOT / "scripts" / "attribution.py"),
                           "report", "--from-npz", "--docs", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in ("attribution_table.md", "attribution.csv"):
        assert (tmp_path / name).read_text() == (DOCS / name).read_text(), name


@pytest.mark.skipif(not (DOCS / "attribution.npz").exists(), reason="no shipped attribution")
def test_attribution_effects_add_up():
    with np.load(DOCS / "attribution.npz") as z:
        design = json.loads(str(z["design"]))
        data = {k: z[k] for k in z.files if k != "design"}
    rows = {r["run"]: r for r in A.effects(design, data)}
    ref, cor = rows["reference"], rows["corrected"]
    # the post-processing fixes leave the solution, hence the proximal outputs, unchanged
    for fix in ("Q19 tree stiffness (post)", "Q22 WIA venous stiffness (post)"):
        for key in ("mpa_sys", "mpa_mean", "cs_art", "cs_ven"):
            assert rows[f"+{fix}"][f"{key}_dnominal"] == 0.0
    # Q22 only changes the veins' wave intensities; Q19 only the trees' outputs
    assert rows["+Q22 WIA venous stiffness (post)"]["wss_cap_beta_dnominal"] == 0.0
    assert rows["+Q22 WIA venous stiffness (post)"]["bew_liv_dnominal"] != 0.0
    assert rows["+Q19 tree stiffness (post)"]["bew_liv_dnominal"] == 0.0
    # the presets' nominal arterial CS difference is carried by the fixes, one at a time
    total = cor["cs_art_nominal"] - ref["cs_art_nominal"]
    on = sum(r["cs_art_dnominal"] for n, r in rows.items() if n.startswith("+"))
    off = -sum(r["cs_art_dnominal"] for n, r in rows.items() if n.startswith("-"))
    assert abs(total) > 1.0
    assert on == pytest.approx(total, rel=0.15) and off == pytest.approx(total, rel=0.15)
