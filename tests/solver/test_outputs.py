"""Quantities of interest reachable from a solution and the --output-dir files."""

import csv

import numpy as np
import pytest
import xarray as xr

from model.cli import main
from model.qoi import cyclic_stretch_percent, subsample, wall_shear_stress
from model.solver import simulate


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("out")
    assert main(["simulate", "K_A=8e5", "alpha=0.85", "--output-dir", str(d)]) == 0
    return d


def _rows(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_output_dir_files_match_their_definitions(run_dir):
    ds = xr.load_dataset(run_dir / "solution.nc", engine="netcdf4")
    assert ds.attrs["param_K_A"] == 8e5 and ds.attrs["param_alpha"] == 0.85
    prox = _rows(run_dir / "proximal.csv")
    assert len(prox) == 512 * 81 and "wss_dyn_cm2" in prox[0]
    sel = [r for r in prox if r["vessel_name"] == "RPA" and r["location"] == "mid"]
    q = np.array([float(r["flow_ml_s"]) for r in sel])
    a = np.array([float(r["area_cm2"]) for r in sel])
    wss = np.array([float(r["wss_dyn_cm2"]) for r in sel])
    np.testing.assert_allclose(wss, wall_shear_stress(q, a), rtol=1e-8)
    np.testing.assert_allclose(q, ds.flow.sel(vessel="RPA", location="mid"), rtol=1e-8)

    cs = _rows(run_dir / "cyclic_stretch.csv")
    assert len(cs) == 81
    row = next(r for r in cs if r["vessel_name"] == "RPA" and r["location"] == "mid")
    area = ds.area.sel(vessel="RPA", location="mid").values
    assert float(row["cs_percent"]) == pytest.approx(
        float(cyclic_stretch_percent(subsample(area))), rel=1e-8)

    wia = _rows(run_dir / "wave_intensity.csv")
    assert len(wia) == 127 * 81
    for r in wia[:500]:
        assert float(r["fcw"]) >= 0 and float(r["fdw"]) >= 0
        assert float(r["bcw"]) <= 0 and float(r["bdw"]) <= 0

    distal = _rows(run_dir / "distal.csv")
    trees = {r["tree"] for r in distal}
    assert trees == {"LIA_D1", "LIA_D2", "LSA_D1", "LSA_D2", "RIA_D1", "RIA_D2", "RSA_D1",
                     "RSA_D2"}
    for tree in trees:
        root = [r for r in distal if r["tree"] == tree and r["node"] == "0"
                and r["side"] == "arterial"]
        assert len(root) == 2  # alpha and beta pathways share the root
        assert root[0]["mean_pressure_mmHg"] == root[1]["mean_pressure_mmHg"]
        art = [float(r["mean_pressure_mmHg"]) for r in distal
               if r["tree"] == tree and r["side"] == "arterial" and r["pathway"] == "alpha"]
        assert np.all(np.diff(art) <= 1e-9)  # mean pressure does not rise downstream


def test_tree_root_flow_equals_terminal_artery_flow():
    sol = simulate()
    for a, tree in zip(sol.network.terminal_arteries, sol.distal()):
        q_artery = sol.blood_flow_ml_s[:, 2, a].mean()
        assert tree.alpha.mean_q_art[0] == pytest.approx(q_artery, rel=2e-3)
        v = sol.network.paired_vein[a]
        assert tree.alpha.mean_q_ven[0] == pytest.approx(sol.blood_flow_ml_s[:, 2, v].mean(),
                                                        rel=2e-3)


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_kept_pathways_give_the_same_record_without_a_second_tree_evaluation(
        preset, monkeypatch):
    # simulate(keep_pathways=True) keeps each tree's pathway admittances from the run's own
    # evaluation: its record is the plain run's bit for bit, and the corrected preset's
    # distal march evaluates no tree again. The reference marches its trees with K_V (Q19),
    # not the network's K_ST, so it evaluates them itself.
    import model.distal as distal
    from model.records import sample_record

    point = {"alpha": 0.88, "lrr_A": 40.0, "r_min": 0.004}
    plain = sample_record(simulate(point, preset=preset))
    kept = simulate(point, preset=preset, keep_pathways=True)
    assert len(kept.pathways) == kept.network.terminal_arteries.size
    calls = []
    original = distal.node_admittances
    monkeypatch.setattr(distal, "node_admittances",
                        lambda *a, **k: calls.append(a) or original(*a, **k))
    record = sample_record(kept)
    assert len(calls) == (0 if preset == "corrected" else kept.pathways.__len__())
    for name, values in plain.items():
        np.testing.assert_array_equal(record[name], values, err_msg=name)
