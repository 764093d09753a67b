"""Kirchhoff's law on the tube network: the potentials that carry a current from a source node
to a sink node.

Nodes hold potentials p (the sink grounded, p = 0); edge e = (i, j) of conductance w_e =
D_e / L_e carries the flux Q_e = w_e (p_i - p_j), and the fluxes sum to the current I0 at the
source and to 0 at every other node but the sink: L(w) p = I0 e_source, with L(w) the graph
Laplacian, its sink row and column replaced by the identity (a Dirichlet condition, exact).
Nodes the current cannot reach (other components, or cut off by tubes of conductance 0) hold
p = 0: ``direct`` grounds them, ``cg`` gives other components a leak of LEAK to ground.

Two solvers, chosen by name (FlowStatic.solver):

- ``direct``: a sparse LU factorisation (SciPy's SuperLU, in float64) on the host, reached
  through ``jax.pure_callback``; its custom VJP solves the adjoint system (L is symmetric, so
  the same one), so gradients are exact.  The fill-reducing ordering is found once per graph;
  a step factorises only the sink's component of the tubes still carrying current; a batch's
  solves run on a thread per core.
- ``cg``: conjugate gradients in JAX (``jax.scipy.sparse.linalg.cg``), matrix-free with a
  Jacobi preconditioner, warm-started from the last step's potentials; differentiable through
  its implicit solve.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.sparse.linalg import splu

LEAK = 1e-12   # ours: cg's conductance to ground of each node outside the sink's component
SOLVERS = ("direct", "cg")


class HostLaplacian:
    """The sparse Laplacian of one graph, solved on the host: its structure and a fill-reducing
    ordering are found once per graph; each call fills in the values.

    Tubes of conductance 0 (cut by the step: ``FlowParams.cut``) are left out: the system is
    solved on the sink's component of the tubes that remain, whose factorisation shrinks as
    the network withers, and every other node gets p = 0 (it carries no flux)."""

    def __init__(self, graph):
        n, e = graph.n_nodes, graph.edges
        self.n, self.i, self.j = n, e[:, 0].astype(np.int64), e[:, 1].astype(np.int64)
        self.component = graph.component
        # The fill-reducing ordering depends on the structure only, not on the values: found
        # once, so that every solve (first or not, alone or in a batch) factorises alike.
        self._structure(np.arange(n))
        a = self._matrix(np.ones(len(self.i)), 0)
        lu = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self.perm = np.argsort(lu.perm_c)   # (N,) int64 nodes in elimination order
        self._structure(self.perm)          # later matrices are built already in this order

    def _structure(self, perm):
        """Where each (row, col) entry lands in CSC order, the nodes numbered by ``perm``."""
        n = self.n
        self.rank = np.empty(n, np.int64)
        self.rank[perm] = np.arange(n)
        ri, rj, diag = self.rank[self.i], self.rank[self.j], self.rank
        rows, cols = np.concatenate([ri, rj, diag]), np.concatenate([rj, ri, diag])
        probe = sp.csc_matrix((np.arange(1, len(rows) + 1, dtype=np.float64), (rows, cols)), shape=(n, n))
        self.indices, self.indptr = probe.indices, probe.indptr
        self.order = probe.data.astype(np.int64) - 1

    def solve(self, w, rhs, sink):
        """Potentials (N,) float64 of L(w) p = rhs, p[sink] = 0 (w: (E,) conductances >= 0)."""
        w = np.asarray(w, np.float64)
        b = np.asarray(rhs, np.float64).copy()
        b[sink] = 0.0
        if (w > 0).all():
            return self._solve_all(w, b, sink)
        return self._solve_live(w, b, sink)

    def _matrix(self, w, sink):
        """L(w) as CSC in the current numbering, sink row and column the identity, and the
        nodes of other components grounded (no current reaches them: p = 0)."""
        other = self.component != self.component[sink]
        off = np.where((self.i == sink) | (self.j == sink) | other[self.i], 0.0, -w)
        diag = np.bincount(self.i, w, self.n) + np.bincount(self.j, w, self.n)
        diag[other] = 1.0
        diag[sink] = 1.0
        entries = np.concatenate([off, off, diag])
        return sp.csc_matrix((entries[self.order], self.indices, self.indptr), shape=(self.n, self.n))

    def _solve_all(self, w, b, sink):
        lu = splu(self._matrix(w, sink), permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return lu.solve(b[self.perm])[self.rank]

    def _solve_live(self, w, b, sink):
        live = w > 0
        i, j, wl = self.i[live], self.j[live], w[live]
        n = self.n
        _, lab = csgraph.connected_components(sp.coo_matrix((wl, (i, j)), shape=(n, n)), directed=False)
        keep = lab == lab[sink]
        nodes = self.perm[keep[self.perm]]          # the component, in elimination order
        loc = np.full(n, -1, np.int64)
        loc[nodes] = np.arange(nodes.size)
        on = keep[i]
        i, j, wl = i[on], j[on], wl[on]
        off = np.where((i == sink) | (j == sink), 0.0, -wl)
        diag = np.bincount(loc[i], wl, nodes.size) + np.bincount(loc[j], wl, nodes.size)
        diag[loc[sink]] = 1.0
        m = nodes.size
        li, lj, d = loc[i], loc[j], np.arange(m)
        rows, cols = np.concatenate([li, lj, d]), np.concatenate([lj, li, d])
        a = sp.csc_matrix((np.concatenate([off, off, diag]), (rows, cols)), shape=(m, m))
        lu = splu(a, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        p = np.zeros(n)
        p[nodes] = lu.solve(b[nodes])
        return p

    def solve_many(self, w, rhs, sink):
        """``solve`` of each row of (B, E) ``w``, (B, N) ``rhs``, (B,) ``sink``, on a thread per
        core: SuperLU releases the GIL, and each row's solve is its own, so a batch equals
        its rows solved one at a time."""
        if len(sink) == 1:
            return self.solve(w[0], rhs[0], int(sink[0]))[None]
        with ThreadPoolExecutor(min(len(sink), os.cpu_count() or 1)) as pool:
            return np.stack(list(pool.map(lambda k: self.solve(w[k], rhs[k], int(sink[k])), range(len(sink)))))


def rhs_of(n, current, source):
    """(N,) right-hand side: ``current`` into ``source``."""
    return jnp.zeros(n, jnp.float32).at[source].set(current)


def direct_solver(graph):
    """``potentials(w, current, source, sink, x0)`` by a host LU factorisation, with an exact
    VJP (``x0``, a starting guess, is not needed by a direct solve)."""
    host = HostLaplacian(graph)
    n = graph.n_nodes
    out = jax.ShapeDtypeStruct((n,), jnp.float32)

    def call(w, rhs, sink):
        def f(w, rhs, sink):   # batched or not: every argument has the same leading batch shape
            batch = np.shape(sink)
            p = host.solve_many(np.reshape(w, (-1, w.shape[-1])), np.reshape(rhs, (-1, n)), np.reshape(sink, -1))
            return p.reshape(batch + (n,)).astype(np.float32)
        return jax.pure_callback(f, out, w, rhs, sink, vmap_method="broadcast_all")

    @jax.custom_vjp
    def potentials(w, current, source, sink, x0=None):
        return call(w, rhs_of(n, current, source), sink)

    def fwd(w, current, source, sink, x0=None):
        p = potentials(w, current, source, sink)
        return p, (w, p, source, sink)

    def bwd(res, p_bar):
        w, p, source, sink = res
        lam = call(w, p_bar.at[sink].set(0.0), sink)   # the adjoint system: L is symmetric
        i, j = graph.edges[:, 0], graph.edges[:, 1]
        w_bar = -(lam[i] - lam[j]) * (p[i] - p[j])
        return w_bar, lam[source], None, None, None

    potentials.defvjp(fwd, bwd)
    return potentials


def laplacian_matvec(graph, w, sink):
    """``x -> L(w) x`` matrix-free, with the sink row and column the identity (as ``direct``)."""
    i, j, n = jnp.asarray(graph.edges[:, 0]), jnp.asarray(graph.edges[:, 1]), graph.n_nodes
    comp = jnp.asarray(graph.component)
    keep = jnp.ones(n, jnp.float32).at[sink].set(0.0)
    leak = jnp.where(comp == comp[sink], 0.0, LEAK)

    def mv(x):
        x = x * keep
        d = w * (x[i] - x[j])
        y = jnp.zeros(n, x.dtype).at[i].add(d).at[j].add(-d) + leak * x
        return y * keep + (1.0 - keep) * x

    diag = jnp.zeros(n, jnp.float32).at[i].add(w).at[j].add(w) + leak
    return mv, jnp.where((keep > 0) & (diag > 0), diag, 1.0)   # a node cut off from every tube: 1


def cg_solver(graph, tol=1e-6, maxiter=None):
    """``potentials(w, current, source, sink, x0)`` by Jacobi-preconditioned CG in JAX."""
    n = graph.n_nodes
    maxiter = maxiter or 10 * n

    def potentials(w, current, source, sink, x0=None):
        mv, diag = laplacian_matvec(graph, w, sink)
        b = rhs_of(n, current, source).at[sink].set(0.0)
        p, _ = jax.scipy.sparse.linalg.cg(mv, b, x0=x0, tol=tol, maxiter=maxiter, M=lambda r: r / diag)
        return p

    return potentials


@functools.lru_cache(maxsize=8)
def _cached(kind, graph, tol, maxiter):
    return direct_solver(graph) if kind == "direct" else cg_solver(graph, tol, maxiter)


def solver(kind, graph, tol=1e-6, maxiter=None):
    """The potentials function of solver ``kind`` (SOLVERS) on ``graph``; one per graph."""
    if kind not in SOLVERS:
        raise ValueError(f"unknown solver {kind!r}; use one of {', '.join(SOLVERS)}")
    return _cached(kind, graph, tol, maxiter)
