"""Ensembles on Dask: a real LocalCluster, hard kill and resume, refusals, failures, status.

The fast tests use the cheap module-level ``model.uq._toy.toy_evaluate``; one ``slow`` test
runs two real model samples.
"""

import functools
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from model import cli
from model.uq import ensemble as ens
from model.uq._toy import toy_evaluate
from model.uq.sampling import check_bounds, training_validation_design
from model.uq.store import StoreError

TOY = "model.uq._toy:toy_evaluate"


@pytest.fixture(scope="module")
def scheduler():
    """One two-worker LocalCluster shared by the tests that pass ``scheduler=``."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def tree(path: Path) -> dict[str, int]:
    """Every file under ``path`` with its mtime (ns), to prove nothing was written."""
    if not path.exists():
        return {}
    return {str(p.relative_to(path)): p.stat().st_mtime_ns for p in path.rglob("*")}


def log_counts(log: Path, X: np.ndarray) -> Counter:
    """How often each design row was evaluated, from the toy's log of parameter tuples."""
    row = {repr(tuple(float(v) for v in x)): i for i, x in enumerate(X)}
    lines = log.read_text().splitlines() if log.exists() else []
    return Counter(row[line] for line in lines)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "model", *args], capture_output=True,
                          text=True, timeout=120)


def status_json(store: Path) -> dict:
    out = run_cli("ensemble", "status", "--store", str(store), "--json")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 1, out.stdout
    status = json.loads(lines[0])
    assert list(status) == ["planned", "done", "failed", "pending"]
    return status


# --------------------------------------------------------------------------- real cluster


def test_local_cluster_two_workers_runs_design_once(tmp_path):
    store, log = tmp_path / "store", tmp_path / "evaluations.log"
    evaluate = functools.partial(toy_evaluate, log=str(log))
    report = ens.run_ensemble(store, 10, seed=3, evaluate=evaluate, n_validation=4, workers=2,
                              dashboard_address=":0", progress=False)
    assert (report.planned, report.done, report.failed, report.pending) == (14, 14, 0, 0)
    assert report.evaluated == 14 and len(report.worker_peak_rss) == 2
    assert report.dashboard.startswith("http")
    assert ens.ensemble_status(store) == {"planned": 14, "done": 14, "failed": 0, "pending": 0}

    # The stored design is the seeded training + independent validation design.
    plan = training_validation_design(10, 4, check_bounds(), "sobol", seed=3)
    X, records, ids = ens.load_ensemble(store)
    np.testing.assert_array_equal(X, plan.X)
    np.testing.assert_array_equal(ids, np.arange(14))
    assert records["y"].shape == (14, 3) and records["series"].shape == (14, 4, 5)
    for i in (0, 13):
        expected = toy_evaluate(dict(zip(check_bounds(), X[i])))
        np.testing.assert_array_equal(records["y"][i], expected["y"])
    Xv, rv, idv = ens.load_ensemble(store, subset="validation", fields=["y"])
    np.testing.assert_array_equal(idv, np.arange(10, 14))
    assert list(rv) == ["y"] and Xv.shape == (4, 8)
    assert set(log_counts(log, X).values()) == {1}

    # Finished: nothing runs again, no cluster is started.
    before = tree(store)
    again = ens.run_ensemble(store, 10, seed=3, evaluate=evaluate, n_validation=4,
                             workers=2, progress=False)
    assert again.evaluated == 0 and again.dashboard is None
    assert tree(store) == before
    assert set(log_counts(log, X).values()) == {1}

    meta = json.loads((store / "design.json").read_text())
    assert meta["seed"] == 3 and meta["design"] == "sobol" and meta["n_validation"] == 4
    assert {"numpy", "scipy", "dask", "distributed", "python"} <= set(meta["versions"])
    assert meta["inflow"] == "reconstructed" and len(meta["inflow_sha256"]) == 64


def _allocator_environ():
    return {name: os.environ.get(name)
            for name in (*ens.WORKER_ALLOCATOR_VARIABLES, "OMP_NUM_THREADS")}


def test_workers_keep_glibcs_adaptive_allocator(monkeypatch):
    # Dask's MALLOC_TRIM_THRESHOLD_ fixes glibc's mmap threshold, and a sample then pays
    # page faults on every large array (0.17 s of 0.56 s when measured): our workers start
    # without it, and keep Dask's one-thread settings for the numerical libraries.
    import dask
    import distributed  # noqa: F401  (loads its configuration)

    assert dask.config.get("distributed.nanny.pre-spawn-environ")["MALLOC_TRIM_THRESHOLD_"]
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with ens._dask_client(1, None, ":0") as client:
        [seen] = client.run(_allocator_environ).values()
    assert seen == {**{name: None for name in ens.WORKER_ALLOCATOR_VARIABLES},
                    "OMP_NUM_THREADS": "1"}


def test_sigkill_then_resume_completes_each_sample_once(tmp_path):
    store, log = tmp_path / "store", tmp_path / "evaluations.log"
    args = ["ensemble", "run", "--store", str(store), "--n", "18", "--n-validation", "2",
            "--workers", "2", "--evaluate", TOY, "--dashboard-address", ":0"]
    env = dict(os.environ, PULMO_TOY_LOG=str(log), PULMO_TOY_DELAY_S="0.3")
    proc = subprocess.Popen([sys.executable, "-m", "model", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    samples = store / "samples"
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if samples.is_dir() and len(list(samples.glob("*.npz"))) >= 3:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI, its nannies and workers
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    time.sleep(0.3)  # let orphaned worker processes, if any, die
    done_at_kill = {p.name: p.stat().st_mtime_ns for p in samples.glob("*.npz")}
    assert 3 <= len(done_at_kill) < 20
    assert ens.ensemble_status(store)["done"] == len(done_at_kill)

    env["PULMO_TOY_DELAY_S"] = "0"
    out = subprocess.run([sys.executable, "-m", "model", *args], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Dask dashboard: http" in out.stderr

    assert status_json(store) == {"planned": 20, "done": 20, "failed": 0, "pending": 0}
    assert sorted(p.name for p in samples.iterdir()) == [f"{i:05d}.npz" for i in range(20)]
    assert not [p for p in store.rglob("*") if p.name.endswith(".tmp")]
    # Records written before the kill were neither rewritten nor re-evaluated.
    assert {n: (samples / n).stat().st_mtime_ns for n in done_at_kill} == done_at_kill
    X = np.load(store / "design.npy")
    counts = log_counts(log, X)
    assert set(counts) == set(range(20))
    for i, c in counts.items():
        if f"{i:05d}.npz" in done_at_kill:
            assert c == 1, f"sample {i} was recomputed after its record was written"
        else:
            assert c <= 2, f"sample {i} evaluated {c} times"


# --------------------------------------------------------------------------- refusals


def _main(capsys, *args: str) -> tuple[int, str]:
    rc = cli.main(["ensemble", "run", *args])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--n", "4", "--bounds", "nope=1:2"], "unknown parameter 'nope'"),
    (["--n", "4", "--bounds", "alpha=0.85:0.85"], "alpha = [0.85, 0.85] are empty"),
    (["--n", "4", "--bounds", "beta=0.7:0.6"], "beta = [0.7, 0.6] are inverted"),
    (["--n", "4", "--bounds", "alpha=0.5:0.9"], "leave its prior range"),
    (["--n", "4", "--bounds", "alpha=0.5:1.2", "--allow-outside-prior"], "(0, 1)"),
    (["--n", "4", "--bounds", "r_min=0.001:0.4", "--allow-outside-prior"], "root radius"),
    (["--n", "4", "--bounds", "alpha=0.81"], "expected NAME=LO:HI"),
    (["--n", "0"], "n = 0 must be a positive integer"),
    (["--n", "-3"], "n = -3 must be a positive integer"),
    (["--n", "4", "--n-validation", "-1"], "n_validation = -1"),
    (["--n", "4", "--workers", "0"], "workers = 0"),
    (["--n", "4", "--inflow", "/no/such/inflow.dat"], "does not exist"),
    (["--n", "4", "--evaluate", "model.uq._toy:nothing"], "cannot import evaluate"),
])
def test_refused_input_exits_2_and_writes_nothing(tmp_path, capsys, args, message):
    store = tmp_path / "store"
    rc, err = _main(capsys, "--store", str(store), *args)
    assert rc == 2
    assert message in err
    assert not store.exists() and list(tmp_path.iterdir()) == []


def test_argparse_refuses_unknown_design(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["ensemble", "run", "--store", str(tmp_path / "s"), "--n", "2",
                  "--design", "halton"])
    assert exc.value.code == 2 and "halton" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_store_of_another_ensemble_is_refused(tmp_path, capsys, scheduler):
    store = tmp_path / "store"
    common = dict(evaluate=toy_evaluate, scheduler=scheduler, progress=False)
    ens.run_ensemble(store, 4, seed=1, n_validation=1, **common)
    before = tree(store)
    changes = [
        dict(n=5), dict(seed=2), dict(design="lhs"), dict(n_validation=2),
        dict(bounds={"alpha": (0.81, 0.9)}), dict(preset="reference"), dict(inflow="generic"),
        dict(evaluate=functools.partial(toy_evaluate, delay_s=0.0)),
    ]
    for change in changes:
        kwargs = {"n": 4, "seed": 1, "n_validation": 1, **common, **change}
        with pytest.raises(StoreError, match="created for another ensemble"):
            ens.run_ensemble(store, **kwargs)
        assert tree(store) == before, change
    # The CLI says which option differs, exits 2, and writes nothing either.
    rc, err = _main(capsys, "--store", str(store), "--n", "4", "--n-validation", "1",
                    "--seed", "1", "--design", "lhs", "--evaluate", TOY,
                    "--scheduler", scheduler)
    assert rc == 2 and "design (--design): store has 'sobol', asked 'lhs'" in err
    assert tree(store) == before
    # seed=None resumes whatever the store was seeded with.
    assert ens.run_ensemble(store, 4, seed=None, n_validation=1, **common).evaluated == 0


def test_non_store_directory_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(StoreError, match="not an ensemble store"):
        ens.run_ensemble(tmp_path, 2, evaluate=toy_evaluate, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    with pytest.raises(StoreError, match="not an ensemble store"):
        ens.ensemble_status(tmp_path)


# --------------------------------------------------------------------------- failures


def test_failed_samples_are_kept_and_retried_only_on_request(tmp_path, capsys, scheduler):
    store, marker = tmp_path / "store", tmp_path / "fixed"
    evaluate = functools.partial(toy_evaluate, fail_above=0.86, fail_marker=str(marker))
    kwargs = dict(evaluate=evaluate, scheduler=scheduler, progress=False, seed=0)
    first = ens.run_ensemble(store, 8, **kwargs)
    X = np.load(store / "design.npy")
    bad = set(np.flatnonzero(X[:, 3] > 0.86).tolist())
    assert 0 < len(bad) < 8
    assert first.newly_failed == len(bad) and first.failed == len(bad)
    assert first.done == 8 - len(bad) and first.pending == 0
    for i in bad:
        note = json.loads((store / "failed" / f"{i:05d}.json").read_text())
        assert note["error"].startswith("ToyFailure: alpha = ")
        assert "on purpose" in note["error"] and "toy_evaluate" in note["traceback"]
        assert note["params"]["alpha"] == X[i, 3] and note["id"] == i
    assert rc_status(capsys, store) == {"planned": 8, "done": 8 - len(bad),
                                        "failed": len(bad), "pending": 0}

    # Without the flag the failures are neither re-run nor dropped.
    marker.touch()
    again = ens.run_ensemble(store, 8, **kwargs)
    assert again.evaluated == 0 and again.failed == len(bad)
    assert {int(p.stem) for p in (store / "failed").glob("*.json")} == bad

    retried = ens.run_ensemble(store, 8, retry_failed=True, **kwargs)
    assert retried.evaluated == len(bad) and retried.newly_failed == 0
    assert (retried.done, retried.failed, retried.pending) == (8, 0, 0)
    assert list((store / "failed").glob("*.json")) == []
    assert rc_status(capsys, store) == {"planned": 8, "done": 8, "failed": 0, "pending": 0}


def rc_status(capsys, store: Path) -> dict:
    """``ensemble status --json`` in-process: exactly one JSON line on stdout."""
    capsys.readouterr()
    assert cli.main(["ensemble", "status", "--store", str(store), "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and out.endswith("\n")
    return json.loads(out)


def test_cli_run_exits_1_on_failures_and_status_lists_them(tmp_path, capsys, scheduler):
    store = tmp_path / "store"
    rc = cli.main(["ensemble", "run", "--store", str(store), "--n", "3", "--scheduler",
                   scheduler, "--evaluate", "model.uq._toy:always_fail"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "Dask dashboard: http" in err and "sample 0 failed: ToyFailure" in err
    assert cli.main(["ensemble", "status", "--store", str(store)]) == 0
    out = capsys.readouterr().out
    assert "0 done, 3 failed, 0 pending of 3" in out and "ToyFailure" in out


# --------------------------------------------------------------------------- real model


@pytest.mark.slow
def test_two_real_model_samples(tmp_path):
    from model.records import RECORD_LAYOUT, check_record, sample_record
    from model.solver import simulate

    store = tmp_path / "store"
    # Near the nominal point: parts of the prior (low beta) still fail the solver's CFL check.
    box = {"K_A": (6.5e5, 7.5e5), "alpha": (0.82, 0.86), "beta": (0.65, 0.69)}
    report = ens.run_ensemble(store, 2, bounds=box, workers=2, dashboard_address=":0",
                              progress=False)
    assert (report.done, report.failed) == (2, 0), ens.store_failures(store)
    X, records, ids = ens.load_ensemble(store)
    assert sorted(records) == sorted(RECORD_LAYOUT)
    for i in range(2):
        check_record({k: v[i] for k, v in records.items()})
    assert all(v.dtype == np.float32 and np.all(np.isfinite(v)) for v in records.values())
    # The worker's record is the in-process one, bit for bit.
    solution = simulate(dict(zip(check_bounds(box), X[0])), settings="corrected")
    direct = sample_record(solution)
    for k in RECORD_LAYOUT:
        np.testing.assert_array_equal(records[k][0], direct[k])
