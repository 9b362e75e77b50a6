"""The linearised model as a Solution (model.linear_model) against the data and the solver."""

import os

import numpy as np
import pytest

import model
from model import io
from model.linear_model import linear_solution, tree_admittances
from model.records import sample_record
from model.solver import prepare_inputs, simulate, tree_impulse_responses
from model.units import PERIOD_S, SCALES


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_tree_admittances_at_the_harmonics_are_the_solvers(preset):
    # The trees' admittances at 2 (K + 1) samples per period are the discrete transform of
    # the solver's impulse responses at the same harmonics (k * rfft(y)), to round-off.
    inp = prepare_inputs({"alpha": 0.86, "r_min": 0.007}, preset=preset)
    y = tree_impulse_responses(inp.network, inp.point, inp.settings)
    k = SCALES.period_nd(PERIOD_S) / inp.settings.steps_per_period
    ref = k * np.fft.rfft(y, axis=-1)[..., :9]
    np.testing.assert_allclose(tree_admittances(inp, 8), ref, rtol=1e-9,
                               atol=1e-12 * np.abs(ref).max())


def test_linear_solution_carries_the_boundary_data():
    # Mean MPA inflow = the cardiac output set; the large veins' atrial ends carry the
    # left-atrial waveform (band-limited to the harmonics kept).
    sol = linear_solution({"alpha": 0.87}, preset="corrected", cardiac_output=4.2,
                          la_mean_pressure=14.0)
    net = sol.network
    q = sol.blood_flow_ml_s[:, 0, net.inflow]
    assert q.mean() * 60.0 / 1000.0 == pytest.approx(4.2, rel=1e-9)
    assert sol.boundary["cardiac_output_l_min"] == pytest.approx(4.2, rel=1e-9)
    p_la = sol.pressure_mmhg[:, 0, net.la_outlets]
    assert p_la.mean() == pytest.approx(14.0, abs=1e-9)
    # the waveform band-limited to 64 harmonics, at the solver's output times s T / 512,
    # s = 1..512: the same to round-off (the time axis is the solver's)
    la = io.resample_period(io.load_la_pressure(None), 8193)[:8192]
    la = la - la.mean() + 14.0
    spec = np.fft.rfft(la)
    spec[65:] = 0.0
    band = np.fft.irfft(spec, 8192)[(16 * np.arange(1, 513)) % 8192]
    raw = la[(16 * np.arange(1, 513)) % 8192]
    for j in range(p_la.shape[1]):
        np.testing.assert_allclose(p_la[:, j], band, atol=1e-9)
        # and close to the waveform itself (RMS; the jump at the period's end rings)
        assert np.sqrt(np.mean((p_la[:, j] - raw) ** 2)) < 0.05  # mmHg
    # mass: the mean inflow leaves through the four large veins
    q_out = sol.blood_flow_ml_s[:, 0, net.la_outlets].sum(axis=1)
    assert q_out.mean() == pytest.approx(q.mean(), rel=1e-9)


@pytest.mark.parametrize("preset, tol", [("corrected", 0.01), ("reference", 0.03)])
def test_linear_solution_is_close_to_the_solver_at_nominal(preset, tol):
    # At the nominal point the nonlinear part of the cycle is small: the linear model's
    # pressure and flow are within 1 % (corrected) / 3 % (reference: coarser scheme) of the
    # solver's, RMS over every vessel, location and time (measured 0.3 / 0.4 % and 1.3 / 1.0 %).
    sol = simulate(preset=preset)
    lin = linear_solution(preset=preset)
    assert lin.pressure_mmhg.shape == sol.pressure_mmhg.shape
    np.testing.assert_array_equal(lin.time_in_cycle_s, sol.time_in_cycle_s)
    rec, rec_lin = sample_record(sol), sample_record(lin)
    for group in ("pressure", "flow", "distal_pressure", "distal_flow"):
        a, b = rec[group].astype(float), rec_lin[group].astype(float)
        rel = np.sqrt(np.mean((a - b) ** 2) / np.mean(a**2))
        assert rel < tol, (group, rel)


def test_linear_solution_validates_like_simulate():
    with pytest.raises(model.ParameterError, match="alpha"):
        linear_solution({"alpha": 2.0})


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_nodal_solve_equals_the_per_vessel_system(preset):
    # The linear model solves the network by nodal analysis (28 node pressures a harmonic);
    # the solver's periodic start by the per-vessel system (54 unknowns p0, q0). Same
    # equations: the same inlet harmonics to round-off.
    from model.linear_model import LinearModel
    from model.linear_network import _harmonic_solve, _harmonics
    from model.solver import Coefficients
    from model.units import DYN_PER_MMHG

    lm = LinearModel(preset)
    inp = lm.inputs({"alpha": 0.9, "r_min": 0.004, "cardiac_output": 8.0})
    Yt = tree_admittances(inp, 64)
    m, ends, _flows, _gamma, _Zc, p0, q0 = lm._harmonic_state(inp, Yt)
    nt, sc = inp.settings.steps_per_period, inp.scales
    k = sc.period_nd(inp.period_s) / nt
    coef = Coefficients.of(inp, k)
    q_in = inp.inflow_ml_s[:nt] / sc.flow
    p_la = inp.la_pressure_mmhg[:nt] * DYN_PER_MMHG / sc.pressure
    omega = 2 * np.pi * np.arange(1, 65) / (nt * k)
    *_, p0_ref, q0_ref = _harmonic_solve(inp.network, m.N, m.hv, m.A0v, m.frv, Yt[..., 1:],
                                         coef.fric, coef.fr2, omega, _harmonics(q_in, 64),
                                         _harmonics(p_la, 64), ends)
    np.testing.assert_allclose(p0, p0_ref, rtol=0, atol=1e-12 * np.abs(p0_ref).max())
    np.testing.assert_allclose(q0, q0_ref, rtol=0, atol=1e-12 * np.abs(q0_ref).max())


def test_the_banded_nodal_elimination_is_a_dense_solve():
    # the nodal matrix is eliminated in its reverse Cuthill-McKee band only, pivoting by
    # rows: on the network's structure with random entries of magnitudes over 12 decades
    # (which makes it pivot), the node pressures are numpy's dense solve of the same system
    from model.io import load_network
    from model.linear_model import _Nodes

    net = load_network("reference")
    nodes = _Nodes(net)
    rng = np.random.default_rng(8)
    V, T, K = net.n_vessels, nodes.tree_nodes.shape[0], 6

    def rand(*shape):
        return (rng.normal(size=shape) + 1j * rng.normal(size=shape)) * 10.0 ** rng.uniform(
            -6, 6, size=shape)

    ch, y_line, Y = rand(V, K), rand(V, K), rand(T, 4, K)
    Y[:, 2] = Y[:, 1]  # trees are reciprocal
    q_in, p_la = rand(K), rand(K)
    p = nodes.solve(ch, y_line, Y, q_in, p_la)
    free = np.flatnonzero(nodes.slot >= 0)
    fixed = np.flatnonzero(nodes.slot < 0)
    for k in range(K):
        G = np.zeros((nodes.n, nodes.n), dtype=complex)
        for v in range(V):
            i, j = nodes.start[v], nodes.end[v]
            G[[i, j], [i, j]] += ch[v, k] * y_line[v, k]
            G[i, j] -= y_line[v, k]
            G[j, i] -= y_line[v, k]
        for t, (a, w) in enumerate(nodes.tree_nodes):
            G[np.ix_([a, w], [a, w])] += Y[t, :, k].reshape(2, 2)
        rhs = -G[np.ix_(free, fixed)] @ np.full(fixed.size, p_la[k])
        rhs[np.flatnonzero(free == nodes.inlet)[0]] += q_in[k]
        want = np.linalg.solve(G[np.ix_(free, free)], rhs)
        np.testing.assert_allclose(p[k, free], want, rtol=1e-9, atol=0)
        np.testing.assert_array_equal(p[k, fixed], p_la[k])


def test_the_banded_elimination_on_random_graphs_in_any_order():
    # the kernel on random connected graphs with their rows in a random order (wide,
    # ragged bands, rows swapped down by the pivoting): numpy's dense solve each time
    from model.linear_model import _nodal_kernel

    rng = np.random.default_rng(9)
    for _ in range(40):
        n = int(rng.integers(6, 24))
        edges = [(int(rng.integers(0, i)), i) for i in range(1, n)]  # a spanning tree
        edges += [tuple(int(x) for x in rng.choice(n, 2, replace=False))
                  for _ in range(int(rng.integers(0, n)))]
        n_tree = int(rng.integers(0, len(edges)))
        vessels, trees = edges[n_tree:], edges[:n_tree]
        start = np.array([a for a, _ in vessels], dtype=np.int64)
        end = np.array([b for _, b in vessels], dtype=np.int64)
        tree_nodes = np.array(trees, dtype=np.int64).reshape(-1, 2)
        fixed = rng.choice(n, int(rng.integers(1, 3)), replace=False)
        free = np.setdiff1d(np.arange(n), fixed)
        slot = np.full(n, -1, dtype=np.int64)
        slot[rng.permutation(free)] = np.arange(free.size)
        inlet = int(free[0])
        K = 2
        mag = 10.0 ** rng.uniform(-4, 4, size=(len(vessels), K))
        ch = rng.normal(size=(len(vessels), K)) + 1j * rng.normal(size=(len(vessels), K))
        y_line = mag * (rng.normal(size=mag.shape) + 1j * rng.normal(size=mag.shape))
        Y = rng.normal(size=(len(trees), 4, K)) + 1j * rng.normal(size=(len(trees), 4, K))
        Y[:, 2] = Y[:, 1]
        q_in = rng.normal(size=K) + 0j
        p_la = rng.normal(size=K) + 0j
        p = np.empty((K, n), dtype=complex)
        assert _nodal_kernel(ch, y_line, Y, q_in, p_la, start, end, tree_nodes, inlet, slot, p)
        for k in range(K):
            G = np.zeros((n, n), dtype=complex)
            for v, (i, j) in enumerate(vessels):
                G[[i, j], [i, j]] += ch[v, k] * y_line[v, k]
                G[i, j] -= y_line[v, k]
                G[j, i] -= y_line[v, k]
            for t, (a, w) in enumerate(trees):
                G[np.ix_([a, w], [a, w])] += Y[t, :, k].reshape(2, 2)
            rhs = -G[np.ix_(free, fixed)] @ np.full(fixed.size, p_la[k])
            rhs[np.flatnonzero(free == inlet)[0]] += q_in[k]
            want = np.linalg.solve(G[np.ix_(free, free)], rhs)
            np.testing.assert_allclose(p[k, free], want, rtol=1e-7,
                                       atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_trees_in_two_threads_give_the_same_record(preset):
    # the trees of a point are split between the calling thread and a helper: the same
    # evaluations, so the same record bit for bit (distal profiles of some trees or all:
    # two small ones are both marched by the helper, the calling thread forming the
    # proximal fields), and the trees kept for the next point are the same too
    from model.linear_model import PROXIMAL_NODES, LinearModel
    from model.structured_tree import tree_nodes

    point = {"alpha": 0.88, "beta": 0.62, "r_min": 0.004, "lrr_A": 35.0, "K_A": 8.0e5}
    one, two = LinearModel(preset, threads=1), LinearModel(preset, threads=2)
    roots = one.network.radius[one.network.terminal_arteries]
    paths = [tree_nodes(float(roots[t]), 0.88, 0.62, 0.004) for t in (2, 3)]
    assert sum(t.pathway("alpha").size + t.pathway("beta").size - 1 for t in paths) < (
        PROXIMAL_NODES)
    for trees in (None, (2,), (), (2, 3)):
        a = one.record(point, trees=trees)
        b = two.record(point, trees=trees)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert one._pool is None and two._pool is not None
    # a K_A move reuses the kept trees in both
    moved = dict(point, K_A=9.0e5)
    a, b = one.record(moved, trees=(2,)), two.record(moved, trees=(2,))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_alongside_work_runs_once_in_the_helper_while_the_record_is_formed():
    # a multi-fidelity prediction hands its PCE to the linear model's helper thread, which
    # runs it once its share of the trees is done (or at once where the trees are kept);
    # the record is the same with it or without, and its error reaches the caller
    import threading

    from model.linear_model import LinearModel

    point = {"alpha": 0.88, "beta": 0.62, "r_min": 0.004, "lrr_A": 35.0, "K_A": 8.0e5}
    plain = LinearModel("reference", threads=2).record(point)
    for threads, where in ((2, "linear-trees"), (1, threading.current_thread().name)):
        lm = LinearModel("reference", threads=threads)
        for p in (point, dict(point, K_A=9.0e5)):  # trees evaluated, then kept
            ran: list[str] = []
            rec = lm.record(p, alongside=lambda ran=ran: ran.append(
                threading.current_thread().name))
            assert ran and all(name.startswith(where) for name in ran) and len(ran) == 1
            if p is point:
                for k in plain:
                    np.testing.assert_array_equal(rec[k], plain[k], err_msg=k)

        def fail():
            raise RuntimeError("alongside failed")

        with pytest.raises(RuntimeError, match="alongside failed"):
            lm.record(dict(point, alpha=0.86), alongside=fail)
        again = lm.record(point)  # the model goes on
        np.testing.assert_array_equal(again["pressure"], plain["pressure"])


def test_a_failed_record_leaves_no_alongside_work_running(monkeypatch):
    # a tree that fails stops the record, and the work handed to the helper beside it has
    # ended when the error reaches the caller (its result is not used)
    import time

    import model.structured_tree as st
    from model.linear_model import LinearModel

    lm = LinearModel("reference", threads=2)
    whole = st.pathways_and_grand_admittance

    def failing(root_radius, *args, **kwargs):
        if root_radius < 0.3:
            raise FloatingPointError("a tree failed")
        return whole(root_radius, *args, **kwargs)

    monkeypatch.setattr(st, "pathways_and_grand_admittance", failing)
    done = []

    def slow():
        time.sleep(0.2)
        done.append(True)

    with pytest.raises(FloatingPointError, match="a tree failed"):
        lm.record({"alpha": 0.86}, alongside=slow)
    assert done == [True]


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_the_scratch_is_made_once_for_the_largest_trees_of_the_prior(preset):
    # each thread's scratch is sized at its first use for the prior's largest trees (its
    # pages faulted in then, not at the first larger tree), so no point of the prior grows
    # it, and the corner of the prior needs all of it
    from model.linear_model import LinearModel
    from model.params import bounds
    from model.structured_tree import tree_frequencies, tree_nodes, tree_work_size

    lm = LinearModel(preset, threads=1)
    lm.record({"alpha": 0.82, "beta": 0.62, "r_min": 0.008})  # small trees
    work = lm._local.work
    held = work.nbytes
    b = bounds()
    corner = {"alpha": b["alpha"][1], "beta": b["beta"][1], "r_min": b["r_min"][0]}
    lm.record(corner)
    assert work.nbytes == held
    roots = lm.network.radius[lm.network.terminal_arteries]
    trees = [tree_nodes(float(r), corner["alpha"], corner["beta"], corner["r_min"])
             for r in roots]
    cases = 2 if preset == "reference" else 1  # the march at K_V, Q19
    omega = tree_frequencies(lm.settings, 2 * lm.K)
    # the marched trees unpruned (two generations' rows), the others pruned (all rows)
    tree = max(max(tree_work_size(t, omega, stiffnesses=cases),
                   tree_work_size(t, omega, prune=True)) for t in trees)
    paths = max(t.pathway("alpha").size + t.pathway("beta").size for t in trees)
    n_d = 2 * (lm.K + 1)
    assert held == 8 * tree + 16 * 4 * paths * (n_d // 2 + 1) + 8 * 2 * paths * n_d


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX")
def test_a_forked_process_evaluates_trees_with_a_helper_of_its_own():
    # a server with --procs forks after its linear model may have started the helper
    # thread; the child inherits the pool but not the thread, and must not hand it work
    import multiprocessing

    from model.linear_model import LinearModel

    lm = LinearModel("corrected", threads=2)
    point = {"alpha": 0.88, "r_min": 0.004}
    parent = lm.record(point, trees=(2,))
    assert lm._pool is not None
    ctx = multiprocessing.get_context("fork")  # (fork: the model is not pickled)
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_record_in_child, args=(lm, dict(point, alpha=0.86), send))
    proc.start()  # the child runs a new point: its trees evaluated anew
    try:
        assert receive.poll(60), "the forked process's record never came"
        child = receive.recv()
    finally:
        proc.join(10)
        if proc.is_alive():
            proc.kill()
    again = lm.record(dict(point, alpha=0.86), trees=(2,))
    for k in again:
        np.testing.assert_array_equal(child[k], again[k], err_msg=k)
    assert parent.keys() == child.keys()


def _record_in_child(lm, point, send):
    send.send(lm.record(point, trees=(2,)))


@pytest.mark.parametrize("preset", ["corrected", "reference"])
def test_record_series_at_the_qoi_times_are_the_solutions_subsampled(preset):
    # The record evaluates the 128 QoI samples (every 4th of the 512-sample period, from
    # t = T/512) directly from the harmonics, the 64th at the transform's Nyquist bin; the
    # solution's 512 samples subsampled give the same record to float32 rounding.
    from model.linear_model import LinearModel
    from model.records import DISTAL_FIELDS, sample_record

    lm = LinearModel(preset)
    point = {"alpha": 0.86, "beta": 0.64, "r_min": 0.005, "lrr_V": 40.0, "K_A": 9.0e5}
    rec = lm.record(point, trees=())
    ref = sample_record(lm.solution(point), include_distal=False)
    assert set(rec) == set(ref) | set(DISTAL_FIELDS)
    for k, v in ref.items():
        scale = float(np.abs(v).max())
        np.testing.assert_allclose(rec[k], v, rtol=3e-7, atol=3e-7 * scale, err_msg=k)
