"""The linearised model as a :class:`~model.solver.Solution`: the solver's cheap companion.

:func:`linear_solution` takes the arguments of :func:`model.solver.simulate` and returns a
solution of the same layout (512 samples, 3 locations, 27 vessels) from the network linearised
about its steady state (:mod:`model.linear_network`): the steady (mean-flow) state plus the
first ``n_harmonics`` harmonics of the periodic solution of the linear transmission-line
network. The trees enter through their admittances at those harmonics only
(:func:`model.structured_tree.grand_admittance` at ``2 K`` samples per period), which
are exactly the solver's (the discrete transform of its impulse responses at the same
harmonics), so the linear model has the trees' discrete structure: the number of vessels of
each tree is an integer function of alpha, beta and r_min, and the split of flow between the
eight trees jumps where a generation appears or disappears, in the solver and in this model
alike.

What it leaves out is the nonlinear part (convective terms, the pressure-area law beyond its
tangent at the mean pressure, the scheme's dispersion). The surrogates of
:mod:`model.uq.accurate` can fit the solver's departure from this model (``low_fidelity``),
which is smoother in the parameters than the solver's outputs themselves.

Units: nondimensional inside (as :mod:`model.kernels`); the solution in mmHg, mL/s and cm^2.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import wait
from typing import NamedTuple

import numpy as np
from numba import njit

from .boundary import ML_S_PER_L_MIN, period_mean
from .linear_network import N_HARMONICS, _harmonics, line_constants
from .params import ModelParameters
from .qoi import QOI_SUBSAMPLE_STEP, QOI_TIME_POINTS
from .solver import Coefficients, Solution, _compile, prepare_inputs, steady_state
from .structured_tree import _as_matrix, grand_admittance
from .units import DYN_PER_MMHG, PERIOD_S, SAMPLES_PER_PERIOD

#: Points whose tree admittances a :class:`LinearModel` keeps (the trees depend on six of
#: the ten inputs: moving another reuses them).
TREE_CACHE = 8

#: Threads that evaluate a point together (the compiled kernels release the GIL): the
#: calling thread and a helper take the point's trees from one queue, longest first; the
#: distal march is split in two groups of about equal work, and the helper runs the
#: caller's ``alongside`` work while the calling thread solves the network.
TREE_THREADS = 2

#: The proximal fields' cost in pathway nodes marched (0.45 ms against 3.3 us a node at
#: the prior's corner, measured): the calling thread, which forms them after its share of
#: the march, takes that many nodes less.
PROXIMAL_NODES = 130

#: Smallest factor sqrt(A / A0) = 1 + P / fr the linear model's areas take (the linear
#: pressure can fall below -fr in extreme corners of the prior, where A would vanish).
MIN_AREA_FACTOR = 0.05


def tree_admittances(inputs, n_harmonics: int = N_HARMONICS, *,
                     known: Mapping[int, np.ndarray] | None = None) -> np.ndarray:
    """The trees' admittances (y11, y12, y21, y22) at harmonics 0..K, (T, 4, K + 1),
    nondimensional (``[Q_art; Q_ven] = Y [P_art; P_ven]``, flows into the tree).

    ``known``: tree index -> its dimensional admittance (F, 2, 2) at harmonics 0..F - 1,
    F > K, already evaluated."""
    net, sc = inputs.network, inputs.scales
    out = np.empty((net.terminal_arteries.size, 4, n_harmonics + 1), dtype=complex)
    for t, a in enumerate(net.terminal_arteries):
        if known is not None and t in known:
            Y = known[t]
        else:
            _, Y = grand_admittance(float(net.radius[a]), inputs.point, inputs.settings,
                                    n_samples=2 * (n_harmonics + 1), blood=inputs.blood,
                                    period_s=inputs.period_s)
        out[t] = Y[:n_harmonics + 1].reshape(-1, 4).T / sc.admittance
    return out


class _Nodes:
    """The linear network as nodal analysis (one network; the harmonics solve it at once).

    Each vessel is a symmetric two-port between the node at its x = 0 end and the node at
    its x = L end: the currents leaving them into the vessel are
    ``[q(0); -q(L)] = (1 / (Zc sinh gL)) [[cosh gL, -1], [-1, cosh gL]] [p(0); p(L)]``
    (the transmission line of :mod:`model.linear_network`); each tree a two-port between its
    artery's and its vein's x = L nodes (``[Q_art; Q_ven] = Y [P_art; P_ven]``). A junction
    is one node (the parent's x = L end and its daughters' x = 0 ends), the MPA inflow is a
    current into the MPA's x = 0 node, and the four large veins' x = 0 nodes are held at
    the left-atrial pressure. That leaves 28 unknown node pressures per harmonic instead of
    the 54 (p0, q0) of the per-vessel form.
    """

    def __init__(self, net) -> None:
        start, end, nid = net.end_nodes()
        self.inlet = int(start[net.inflow])
        fixed = np.array([start[v] for v in net.la_outlets], dtype=np.int64)
        free = np.setdiff1d(np.arange(nid), fixed)
        self.n = nid
        ta = net.terminal_arteries
        tv = net.paired_vein[ta]
        #: each tree's artery and vein nodes (their vessels' x = L ends), (T, 2)
        self.tree_nodes = np.ascontiguousarray(np.stack([end[ta], end[tv]], axis=1),
                                               dtype=np.int64)
        #: each node's row among the free nodes, -1 for the left-atrial ones; the rows in
        #: reverse Cuthill-McKee order, which keeps the matrix's nonzeros (and the
        #: elimination's fill) in a narrow band about its diagonal
        self.slot = np.full(nid, -1, dtype=np.int64)
        self.slot[free[_band_order(free, start, end, self.tree_nodes)]] = np.arange(free.size)
        self.start = np.ascontiguousarray(start, dtype=np.int64)
        self.end = np.ascontiguousarray(end, dtype=np.int64)

    def solve(self, ch: np.ndarray, y_line: np.ndarray, Y: np.ndarray, q_in: np.ndarray,
              p_la: np.ndarray) -> np.ndarray:
        """Node pressures (K, n) from ch = cosh gL and y_line = 1/(Zc sinh gL), (V, K), the
        trees' admittances (T, 4, K) and the inflow and left-atrial harmonics (K,)."""
        K = ch.shape[1]
        p = np.empty((K, self.n), dtype=complex)
        ok = _nodal_kernel(np.ascontiguousarray(ch), np.ascontiguousarray(y_line),
                           np.ascontiguousarray(Y), np.ascontiguousarray(q_in, dtype=complex),
                           np.ascontiguousarray(p_la, dtype=complex), self.start, self.end,
                           self.tree_nodes, self.inlet, self.slot, p)
        if not ok:
            raise np.linalg.LinAlgError("singular nodal matrix of the linear network")
        return p


def _band_order(free: np.ndarray, start: np.ndarray, end: np.ndarray,
                tree_nodes: np.ndarray) -> np.ndarray:
    """Positions into ``free`` in reverse Cuthill-McKee order of the nodal matrix's graph
    (vessels and trees join their two nodes)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    where = np.full(max(int(start.max()), int(end.max()), int(tree_nodes.max())) + 1, -1)
    where[free] = np.arange(free.size)
    pairs = np.concatenate([np.stack([start, end], axis=1), tree_nodes])
    a, b = where[pairs[:, 0]], where[pairs[:, 1]]
    keep = (a >= 0) & (b >= 0)
    a, b = a[keep], b[keep]
    graph = coo_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])),
                       shape=(free.size, free.size)).tocsr()
    return np.asarray(reverse_cuthill_mckee(graph, symmetric_mode=True), dtype=np.int64)


@njit(cache=True, error_model="numpy", inline="always")
def _stamp(G, b, slot, r, c, val, known):
    # entry (r, c) of the nodal matrix: into G between free nodes; a left-atrial column's
    # current (its pressure known) moves to the right-hand side; its rows are dropped
    sr = slot[r]
    if sr < 0:
        return
    sc = slot[c]
    if sc < 0:
        b[sr] -= val * known
    else:
        G[sr, sc] += val


@njit(cache=True, error_model="numpy", nogil=True)
def _nodal_kernel(ch, y_line, Y, q_in, p_la, start, end, tree_nodes, inlet, slot, p):
    """The nodal analysis of :class:`_Nodes` harmonic by harmonic: assemble the free nodes'
    admittance matrix (vessels, then trees; the left-atrial nodes' known pressure moved to
    the right-hand side), solve it by Gaussian elimination with partial pivoting, and write
    every node's pressure into ``p`` (K, n). ``slot[node]``: its row among the free nodes,
    -1 for the left-atrial ones. The elimination visits only where nonzeros can be: row r
    holds none beyond column ``last[r]``, column c none below row ``reach[c]`` (the same
    pivots and operations as on the whole matrix, less the ones on zeros). Returns False
    for a singular matrix."""
    V, K = ch.shape
    n = slot.size
    nf = 0
    for i in range(n):
        if slot[i] >= 0:
            nf += 1
    G = np.empty((nf, nf), dtype=np.complex128)
    b = np.empty(nf, dtype=np.complex128)
    last = np.empty(nf, dtype=np.int64)
    reach = np.empty(nf, dtype=np.int64)
    T = tree_nodes.shape[0]
    # the matrix's structure, the same at every harmonic: row r's last nonzero column
    last0 = np.arange(nf)
    for v in range(V + T):
        i = slot[start[v]] if v < V else slot[tree_nodes[v - V, 0]]
        j = slot[end[v]] if v < V else slot[tree_nodes[v - V, 1]]
        if i >= 0 and j >= 0:
            last0[i] = max(last0[i], j)
            last0[j] = max(last0[j], i)
    for k in range(K):
        G[:, :] = 0.0
        b[:] = 0.0
        known = p_la[k]
        for v in range(V):
            d = ch[v, k] * y_line[v, k]
            o = -y_line[v, k]
            i = start[v]
            j = end[v]
            # (four calls, not a loop over a tuple of entries: that one costs 30 ns each)
            _stamp(G, b, slot, i, i, d, known)
            _stamp(G, b, slot, j, j, d, known)
            _stamp(G, b, slot, i, j, o, known)
            _stamp(G, b, slot, j, i, o, known)
        for t in range(T):
            a = tree_nodes[t, 0]
            w = tree_nodes[t, 1]
            _stamp(G, b, slot, a, a, Y[t, 0, k], known)
            _stamp(G, b, slot, a, w, Y[t, 1, k], known)
            _stamp(G, b, slot, w, a, Y[t, 2, k], known)
            _stamp(G, b, slot, w, w, Y[t, 3, k], known)
        b[slot[inlet]] += q_in[k]
        last[:] = last0
        reach[:] = last0  # structurally symmetric: column c's last row is row c's last column
        # elimination with partial pivoting (|re| + |im|), then back substitution
        for c in range(nf):
            bottom = reach[c]
            piv = c
            best = abs(G[c, c].real) + abs(G[c, c].imag)
            for r in range(c + 1, bottom + 1):
                size = abs(G[r, c].real) + abs(G[r, c].imag)
                if size > best:
                    best = size
                    piv = r
            if best == 0.0:
                return False
            if piv != c:
                for j in range(c, max(last[c], last[piv]) + 1):
                    tmp = G[c, j]
                    G[c, j] = G[piv, j]
                    G[piv, j] = tmp
                tmp = b[c]
                b[c] = b[piv]
                b[piv] = tmp
                tmp_last = last[c]
                last[c] = last[piv]
                last[piv] = tmp_last
            inv = 1.0 / G[c, c]
            right = last[c]
            widest = right
            for r in range(c + 1, bottom + 1):
                f = G[r, c] * inv
                if f != 0.0:
                    for j in range(c + 1, right + 1):
                        G[r, j] -= f * G[c, j]
                    b[r] -= f * b[c]
                    last[r] = max(last[r], right)
                widest = max(widest, last[r])
            # rows c + 1..bottom (the fill, and a row swapped down) may now hold nonzeros
            # up to column ``widest``
            for j in range(c + 1, widest + 1):
                reach[j] = max(reach[j], bottom)
        for c in range(nf - 1, -1, -1):
            acc = b[c]
            for j in range(c + 1, last[c] + 1):
                acc -= G[c, j] * b[j]
            b[c] = acc / G[c, c]
        for i in range(n):
            p[k, i] = b[slot[i]] if slot[i] >= 0 else known
    return True


class LinearModel:
    """The linear model of one set-up (preset, network, waveforms), for many points.

    What does not depend on the point (the network, the waveforms, where the equations put
    their coefficients) is done once; :meth:`solution` and :meth:`record` then take a point.

    Parameters
    ----------
    preset : str, optional
        Numerical settings preset (default ``'corrected'``); or ``settings``.
    settings : Settings, optional
    inflow, la : as for :func:`model.solver.simulate` (file names or arrays).
    n_harmonics : int
        Harmonics kept.
    blood, period_s : as for :func:`model.solver.simulate`.
    threads : int
        1: a point's trees one after the other; 2 (default): in two groups, one of them in
        a helper thread (:data:`TREE_THREADS`).
    """

    def __init__(self, preset: str | None = None, *, settings=None,
                 inflow="reconstructed", la=None, n_harmonics: int = N_HARMONICS,
                 blood=None, period_s: float = PERIOD_S, network=None,
                 threads: int = TREE_THREADS) -> None:
        from . import io as _io
        from .settings import resolve

        self.settings = resolve(preset if preset is not None else settings)
        self.network = network if network is not None else _io.load_network(
            self.settings.network)
        self.inflow = (np.asarray(inflow, dtype=float) if isinstance(inflow, np.ndarray)
                       else _io.load_inflow(inflow))
        self.la = (np.asarray(la, dtype=float) if isinstance(la, np.ndarray)
                   else _io.load_la_pressure(la))
        self.K = min(int(n_harmonics), SAMPLES_PER_PERIOD // 2 - 1)
        self.blood, self.period_s = blood, period_s
        self.nodes = _Nodes(self.network)
        #: the last few points' tree admittances (read-only once stored)
        self._trees: dict[tuple, tuple] = {}
        self._lock = threading.Lock()
        self.threads = max(1, int(threads))
        self._pool = None  # the helper thread, started on first use
        self._pool_pid = 0  # the process that started it
        self._local = threading.local()  # each thread's scratch (trees, march)

    def inputs(self, params, *, allow_outside_prior: bool = False, **boundary):
        """The validated run inputs of a point (:func:`model.solver.prepare_inputs`)."""
        return prepare_inputs(params, settings=self.settings, inflow=self.inflow, la=self.la,
                              network=self.network, blood=self.blood, period_s=self.period_s,
                              allow_outside_prior=allow_outside_prior, **boundary)

    def _workspace(self):
        """The calling thread's scratch (a model may serve several threads), made on its
        first use large enough for the prior's largest trees and written once: a scratch
        that grew with the trees would fault its new pages in, a millisecond or two, at
        the first points with larger trees than any before."""
        from .workspace import Workspace

        work = getattr(self._local, "work", None)
        if work is None:
            work = self._local.work = Workspace()
            for name, (size, dtype) in self._largest_scratch().items():
                work.array(name, (size,), dtype).fill(0.0)
        return work

    def _largest_scratch(self) -> dict[str, tuple[int, type]]:
        """The scratch the prior's largest trees need here (its largest alpha and beta,
        its smallest r_min): the tree kernel's for the largest tree, at the model's
        harmonics and stiffnesses (two where the march takes K_V, Q19), and the march's
        spectra and pressure series for the pathways of one tree (it marches them tree by
        tree)."""
        from .params import bounds
        from .structured_tree import tree_frequencies, tree_nodes, tree_work_size

        b = bounds()
        trees = [tree_nodes(float(r), b["alpha"][1], b["beta"][1], b["r_min"][0])
                 for r in self.network.radius[self.network.terminal_arteries]]
        omega = tree_frequencies(self.settings, 2 * self.K)
        stiffnesses = 2 if self.settings.micro_tree_K == "K_V" else 1
        # the marched trees unpruned, the others pruned (a row per node)
        tree = max(max(tree_work_size(t, omega, stiffnesses=stiffnesses),
                       tree_work_size(t, omega, prune=True)) for t in trees)
        nodes = max(t.pathway("alpha").size + t.pathway("beta").size for t in trees)
        n_d = 2 * (self.K + 1)
        return {"tree": (tree, np.float64),
                "march_spectra": (4 * nodes * (n_d // 2 + 1), np.complex128),
                "march_series": (2 * nodes * n_d, np.float64)}

    def _helper(self):
        """The helper thread (one worker, started on first use)."""
        with self._lock:
            # a forked process (a server's --procs) inherits the pool but not its thread:
            # work handed to it would wait forever, so it starts its own
            if self._pool is None or self._pool_pid != os.getpid():
                from concurrent.futures import ThreadPoolExecutor

                self._pool = ThreadPoolExecutor(1, thread_name_prefix="linear-trees")
                self._pool_pid = os.getpid()
        return self._pool

    def _evaluate_trees(self, inp, trees: Sequence[int], k_micro: float, n_d: int,
                        alongside=None):
        """The network's tree admittances (T, 4, K + 1) and the pathway admittances of
        ``trees`` (tree -> NodeAdmittances) at harmonics 0..n_d / 2 (which must include
        0..K): the marched trees once each, where they are the network's (stiffness K_ST)
        or in one pass with it (K_V, Q19), shared by :data:`TREE_THREADS` threads; and the
        future of ``alongside``, handed to the helper after its trees (None if not)."""
        from .structured_tree import node_admittances, pathways_and_grand_admittance

        net, pt = inp.network, inp.point
        radius = net.radius[net.terminal_arteries]
        own = k_micro == float(pt.K_ST)  # the network's trees are the marched ones

        def march(t):
            return node_admittances(float(radius[t]), pt, inp.settings, stiffness=k_micro,
                                    n_samples=n_d, blood=inp.blood, store="pathways",
                                    period_s=inp.period_s, workspace=self._workspace())

        def grand(t):
            return grand_admittance(float(radius[t]), pt, inp.settings, n_samples=n_d,
                                    blood=inp.blood, period_s=inp.period_s,
                                    workspace=self._workspace())[1]

        def both(t):  # marched at k_micro, the network's at K_ST: one pass
            return pathways_and_grand_admittance(
                float(radius[t]), pt, inp.settings, stiffness=k_micro, n_samples=n_d,
                blood=inp.blood, period_s=inp.period_s, workspace=self._workspace())

        jobs = [(march if own else both, t) for t in trees]
        jobs += [(grand, t) for t in range(radius.size) if t not in trees]
        # a tree's nodes grow as log(r0 / r_min)^2; a march stores its pathways too, and
        # both stiffnesses in one pass cost about two evaluations (measured): the longest
        # first, each taken by whichever thread is free (the threads' shares differ by at
        # most the last tree, however the estimate errs)
        factor = {march: 1.3, grand: 1.0, both: 2.1}
        cost = [(math.log(max(float(radius[t]) / pt.r_min, 1.0)) ** 2 + 1.0) * factor[f]
                for f, t in jobs]
        order = iter(sorted(range(len(jobs)), key=lambda j: -cost[j]))
        take = threading.Lock()
        results: dict[int, object] = {}
        failed = threading.Event()

        def run():
            while not failed.is_set():
                with take:
                    j = next(order, None)
                if j is None:
                    return
                try:
                    results[j] = jobs[j][0](jobs[j][1])
                except BaseException:
                    failed.set()  # the other thread stops at its next tree
                    raise

        pending = None
        if self.threads > 1 and len(jobs) > 1:
            pool = self._helper()
            helper = pool.submit(run)
            if alongside is not None:
                pending = pool.submit(alongside)
            try:
                try:
                    run()
                finally:
                    wait([helper])
                helper.result()
            except BaseException:
                if pending is not None:  # not left running past a failed record
                    wait([pending])
                raise
        else:
            run()
        pathways = {t: results[j] for j, (f, t) in enumerate(jobs) if f is march}
        known = {t: results[j] for j, (f, t) in enumerate(jobs) if f is grand}
        known.update({t: _as_matrix(tr.packed_node[0]) for t, tr in pathways.items()})
        for j, (f, t) in enumerate(jobs):
            if f is both:
                pathways[t], known[t] = results[j]
        return tree_admittances(inp, self.K, known=known), pathways, pending

    def _harmonic_state(self, inp, Yt):
        """Steady ends and flows, and the harmonics of every vessel's inlet (V, K)."""
        net, sc, settings = inp.network, inp.scales, inp.settings
        nt = settings.steps_per_period
        K = self.K
        k = sc.period_nd(inp.period_s) / nt
        m = _compile(net, inp.point, settings, k, sc)
        coef = Coefficients.of(inp, k)
        q_in = inp.inflow_ml_s[:nt] / sc.flow
        p_la = inp.la_pressure_mmhg[:nt] * DYN_PER_MMHG / sc.pressure
        ends, flows = steady_state(net, m, None, k, coef.fric, coef.fr2, float(q_in.mean()),
                                   float(p_la.mean()), conductance=Yt[:, 0, 0].real)
        omega = 2.0 * np.pi * np.arange(1, K + 1) / (nt * k)
        gamma, Zc, ch, sh = line_constants(m.N, m.hv, m.A0v, m.frv, coef.fric, coef.fr2,
                                           omega, ends)
        y_line = 1.0 / (Zc * sh)
        p = self.nodes.solve(ch, y_line, Yt[..., 1:], _harmonics(q_in, K), _harmonics(p_la, K))
        p0 = p[:, self.nodes.start].T  # (V, K)
        pL = p[:, self.nodes.end].T
        q0 = (ch * p0 - pL) * y_line
        return m, ends, flows, gamma, Zc, p0, q0

    def solution(self, params=None, **kwargs) -> Solution:
        """The linear model's :class:`~model.solver.Solution` at a point (as
        :func:`linear_solution`); ``kwargs``: boundary inputs, ``allow_outside_prior``."""
        t_start = time.perf_counter()
        inp = self.inputs(params, **kwargs)
        harmonics, _, _ = self._solve(inp)
        sol = self._solution(inp, harmonics)
        wall = time.perf_counter() - t_start
        return dataclasses.replace(sol, wall_time_s=wall, timings={"linear_model_s": wall})

    def _solve(self, inp, trees: Sequence[int] = (), alongside=None):
        """The harmonics at the recorded nodes (:class:`_Harmonics`), and for the trees
        ``trees`` (indices in terminal-artery order) their distal pressures at 2 (K + 1)
        samples and pathway admittances; and the future of ``alongside`` where the helper
        thread took it (None where it did not: the caller runs it)."""
        from .distal import micro_stiffness

        n_d = 2 * (self.K + 1)
        # the trees at harmonics 0..K, all the model has: the distal pressures' Nyquist
        # harmonic (K + 1 of their n_d samples) is zero, and the march leaves it out
        n_tree = 2 * self.K
        k_micro = micro_stiffness(inp.point, inp.settings)
        pt = inp.point
        # the trees depend on these only: a move of K_A (or of K_V in the corrected preset)
        # or of the boundary inputs reuses them
        key = (pt.alpha, pt.beta, pt.lrr_A, pt.lrr_V, pt.r_min, pt.K_ST, k_micro, tuple(trees))
        cached = self._trees.get(key)
        pending = None
        if cached is not None:
            Yt, pathways = cached
            if alongside is not None and self.threads > 1:
                pending = self._helper().submit(alongside)
        else:
            Yt, pathways, pending = self._evaluate_trees(inp, trees, k_micro, n_tree,
                                                         alongside)
            with self._lock:  # one model may serve several threads (a server)
                while len(self._trees) >= TREE_CACHE:
                    self._trees.pop(next(iter(self._trees)))
                self._trees[key] = (Yt, pathways)
        try:
            return self._network(inp, Yt, pathways, n_d) + (pending,)
        except BaseException:
            if pending is not None:  # not left running past a failed record
                wait([pending])
            raise

    def _network(self, inp, Yt, pathways, n_d: int):
        """The harmonics at the recorded nodes and the trees' distal pressures (as
        :meth:`_solve`) from the trees' admittances."""
        sc = inp.scales
        m, ends, flows, gamma, Zc, p0, q0 = self._harmonic_state(inp, Yt)
        # harmonics at the recorded nodes (x = 0, mid, L); at x = 0 they are the inlet's
        V, K = p0.shape
        length = m.N * m.hv
        x = m.x_cm / sc.length  # (3, V)
        ph = np.empty((3, V, K), dtype=complex)
        qh = np.empty((3, V, K), dtype=complex)
        ph[0], qh[0] = p0, q0
        gx = gamma[None, :, :] * x[1:, :, None]  # (2, V, K)
        cx, sx = np.cosh(gx), np.sinh(gx)
        ph[1:] = cx * p0[None] - Zc[None] * sx * q0[None]
        qh[1:] = -sx * p0[None] / Zc[None] + cx * q0[None]
        p_mean = ends[:, 0][None] + (ends[:, 1] - ends[:, 0])[None] * x / length[None]
        q_mean = np.broadcast_to(flows, x.shape)
        distal = None
        if pathways:  # the distal (x = L) pressures at 2 (K + 1) samples: all K harmonics
            distal = (_series(p_mean[2], ph[2], n_d) * sc.pressure / DYN_PER_MMHG, pathways)
        return _Harmonics(m, p_mean, q_mean, ph, qh), distal

    def _solution(self, inp, h: _Harmonics) -> Solution:
        """One period of 512 samples at t = s T / 512, s = 1..512 (the solver's output
        times) from the recorded nodes' harmonics."""
        net, sc, m = inp.network, inp.scales, h.model
        P = _series(h.p_mean, h.ph, SAMPLES_PER_PERIOD)
        Q = _series(h.q_mean, h.qh, SAMPLES_PER_PERIOD)
        factor = np.maximum(1.0 + P / m.frv, MIN_AREA_FACTOR)
        area = m.A0v * factor**2 * sc.length**2
        n = SAMPLES_PER_PERIOD
        t_cycle = np.arange(1, n + 1) * inp.period_s / n
        given = {key: v for key, v in inp.boundary.as_dict().items() if v is not None}
        boundary_used = {
            "cardiac_output_l_min": period_mean(inp.inflow_ml_s) / ML_S_PER_L_MIN,
            "la_mean_pressure_mmhg": period_mean(inp.la_pressure_mmhg),
            "set": given,
        }
        return Solution(inp.point, inp.settings, net, t_cycle,
                        P * sc.pressure / DYN_PER_MMHG, Q * sc.flow, area, m.x_cm, 0, (), 0.0,
                        {}, inp.inflow_ml_s, inp.la_pressure_mmhg, boundary_used,
                        inp.period_s, inp.blood)

    def _qoi_series(self, inp, h: _Harmonics) -> tuple[np.ndarray, ...]:
        """The records' 128-point series (vessel, location, time) of pressure [mmHg], flow
        [mL/s] and area [cm^2]: the 512-sample period's every 4th sample (t = (4 j + 1)
        T / 512, as :func:`model.qoi.subsample` keeps them), evaluated there directly."""
        sc, m = inp.scales, h.model
        n = QOI_TIME_POINTS
        P = _series_at(h.p_mean, h.ph, n, 1.0 / QOI_SUBSAMPLE_STEP)  # (3, V, n)
        Q = _series_at(h.q_mean, h.qh, n, 1.0 / QOI_SUBSAMPLE_STEP)
        factor = np.maximum(1.0 + P / m.frv[:, None], MIN_AREA_FACTOR)
        area = m.A0v[:, None] * factor**2 * sc.length**2
        # flow positive in the direction of blood flow, as Solution.blood_flow_ml_s (Q5)
        sign = np.where(inp.network.is_vein, -1.0, 1.0)[:, None]
        return (np.transpose(P * sc.pressure / DYN_PER_MMHG, (1, 0, 2)),
                np.transpose(Q * sc.flow * sign, (1, 0, 2)), np.transpose(area, (1, 0, 2)))

    def record(self, params=None, *, trees: Sequence[int] | None = None,
               alongside: Callable[[], object] | None = None,
               **kwargs) -> dict[str, np.ndarray]:
        """The per-sample record (:func:`model.records.sample_record`) of the linear model
        at a point; its distal profiles march the trees with the distal pressures at
        2 (K + 1) samples per period (all the harmonics the model has).

        ``trees``: march only these trees (indices in terminal-artery order; the others'
        distal profiles are NaN), e.g. the one a dashboard shows. ``alongside``: work of
        the caller's that does not need the record (a callable of no arguments, e.g. the
        PCE of a multi-fidelity surrogate), run in the helper thread once it is done with
        its share of the trees, while this thread solves the network; it has run when
        this returns, and what it raises is raised here. ``kwargs``: boundary inputs and
        ``allow_outside_prior``."""
        from .records import DISTAL_FIELDS, RECORD_DTYPE, RECORD_LAYOUT, check_record

        inp = self.inputs(params, **kwargs)
        n_trees = inp.network.terminal_arteries.size
        chosen = tuple(range(n_trees)) if trees is None else tuple(sorted(set(trees)))
        pending = None
        try:
            harmonics, distal, pending = self._solve(inp, chosen, alongside)
            if distal is None:
                rec = self._proximal(inp, harmonics)
                rec.update({k: np.full(RECORD_LAYOUT[k].shape, np.nan)
                            for k in DISTAL_FIELDS})
            else:
                rec = self._distal_and_proximal(inp, harmonics, *distal)
        finally:
            if pending is not None:
                wait([pending])  # never left running past the record, even a failed one
        if pending is not None:
            pending.result()
        elif alongside is not None:
            alongside()
        out = {k: np.ascontiguousarray(v, dtype=RECORD_DTYPE) for k, v in rec.items()}
        check_record(out)
        return out

    def _proximal(self, inp, harmonics: _Harmonics) -> dict[str, np.ndarray]:
        from .records import proximal_fields
        from .units import Blood

        blood = inp.blood if inp.blood is not None else Blood()
        return proximal_fields(*self._qoi_series(inp, harmonics), inp.point, inp.network,
                               inp.settings, blood, inp.period_s)

    def _distal_and_proximal(self, inp, harmonics: _Harmonics, p_distal: np.ndarray,
                             pathways: Mapping[int, object]) -> dict[str, np.ndarray]:
        """The record's proximal fields and the distal profiles of the trees
        ``pathways``: with a helper thread, the trees are marched in two groups, one of
        them in the helper while this thread marches the other and forms the proximal
        fields, of about equal work (pathway nodes, the proximal fields counted as
        :data:`PROXIMAL_NODES`); each tree's profiles are its own: the same, bit for bit, in
        any grouping."""
        from .records import pathway_profiles

        def profiles(group):
            return pathway_profiles(inp.network, p_distal, inp.point, inp.settings,
                                    blood=inp.blood, period_s=inp.period_s,
                                    trees={t: pathways[t] for t in group},
                                    workspace=self._workspace())

        chosen = sorted(pathways)
        if self.threads == 1 or len(chosen) < 2:
            rec = self._proximal(inp, harmonics)
            rec.update(profiles(chosen))
            return rec
        size = {t: pathways[t].stored.size for t in chosen}
        groups: list[list[int]] = [[], []]
        load = [PROXIMAL_NODES, 0]  # this thread's group first
        for t in sorted(chosen, key=lambda t: -size[t]):
            g = int(load[1] < load[0])
            groups[g].append(t)
            load[g] += size[t]
        other = self._helper().submit(profiles, groups[1])  # never empty: it has the first
        try:
            prof = profiles(groups[0]) if groups[0] else None
            rec = self._proximal(inp, harmonics)
        finally:
            wait([other])
        rest = other.result()
        if prof is None:
            prof = rest
        else:
            for name, values in prof.items():
                values[groups[1]] = rest[name][groups[1]]
        rec.update(prof)
        return rec


class _Harmonics(NamedTuple):
    """The linear model's harmonics at the recorded nodes (x = 0, mid, L) of every vessel:
    means (3, V) and amplitudes (3, V, K) of pressure and flow, nondimensional."""

    model: object
    p_mean: np.ndarray
    q_mean: np.ndarray
    ph: np.ndarray
    qh: np.ndarray


def _series_at(mean: np.ndarray, amp: np.ndarray, n: int, shift: float) -> np.ndarray:
    """mean + 2 Re sum_j amp_j exp(i w_j t) at t = (s + shift) T / n, s = 0..n-1:
    mean.shape + (n,) from mean (...) and amp (..., K), K <= n/2 (the K = n/2 harmonic,
    at the transform's Nyquist bin, enters through its real part at those times)."""
    K = amp.shape[-1]
    if K > n // 2:
        raise ValueError(f"{K} harmonics need at least {2 * K} samples, not {n}")
    b = amp * np.exp(2j * np.pi * np.arange(1, K + 1) * shift / n)
    spec = np.zeros(amp.shape[:-1] + (n // 2 + 1,), dtype=complex)
    spec[..., 1:K + 1] = n * b
    if K == n // 2:
        spec[..., K] = 2.0 * n * b[..., -1].real
    return mean[..., None] + np.fft.irfft(spec, n, axis=-1)


def _series(mean: np.ndarray, amp: np.ndarray, n: int) -> np.ndarray:
    """One period at t = s T / n, s = 1..n, of mean + 2 Re sum_j amp_j exp(i w_j t):
    (n,) + mean.shape from mean (...) and amp (..., K)."""
    K = amp.shape[-1]
    spec = np.zeros(amp.shape[:-1] + (n // 2 + 1,), dtype=complex)
    spec[..., 1:K + 1] = n * amp
    vals = mean[..., None] + np.fft.irfft(spec, n, axis=-1)
    return np.moveaxis(np.roll(vals, -1, axis=-1), -1, 0)


def linear_solution(params: Mapping[str, float] | ModelParameters | None = None, *,
                    n_harmonics: int = N_HARMONICS, **kwargs) -> Solution:
    """The linearised model's periodic solution, laid out as :func:`~model.solver.simulate`'s.

    Parameters
    ----------
    params, **kwargs
        As for :func:`model.solver.simulate` (preset or settings, boundary inputs
        ``cardiac_output`` and ``la_mean_pressure``, waveforms ``inflow`` and ``la``,
        network, blood, period, allow_outside_prior).
    n_harmonics : int
        Harmonics kept (the MPA inflow's energy above the 64th is ~1e-5 of it).

    Returns
    -------
    Solution
        ``periods = 0`` and an empty ``sse_history``: no period was integrated.

    Raises
    ------
    ParameterError
        Invalid parameters or boundary inputs (the checks of :func:`simulate`).
    """
    boundary = {k: kwargs.pop(k) for k in ("cardiac_output", "la_mean_pressure",
                                           "allow_outside_prior") if k in kwargs}
    return LinearModel(n_harmonics=n_harmonics, **kwargs).solution(params, **boundary)
