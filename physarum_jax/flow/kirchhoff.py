"""Kirchhoff's law on the tube network: the potentials that carry a current from a source node
to a sink node.

Nodes hold potentials p (the sink grounded, p = 0); edge e = (i, j) of conductance w_e =
D_e / L_e carries the flux Q_e = w_e (p_i - p_j), and the fluxes sum to the current I0 at the
source and to 0 at every other node but the sink: L(w) p = I0 e_source, with L(w) the graph
Laplacian, its sink row and column replaced by the identity (a Dirichlet condition, exact).
Nodes of other components hold no current; a leak of LEAK to ground there keeps L(w)
invertible without touching the query's own component.

Two solvers, chosen by name (FlowStatic.solver):

- ``direct``: a sparse LU factorisation (SciPy's SuperLU, in float64) on the host, reached
  through ``jax.pure_callback``; its custom VJP solves the adjoint system (L is symmetric, so
  the same one), so gradients are exact.
- ``cg``: conjugate gradients in JAX (``jax.scipy.sparse.linalg.cg``), matrix-free with a
  Jacobi preconditioner, warm-started from the last step's potentials; differentiable through
  its implicit solve.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

LEAK = 1e-12   # ours: conductance to ground of each node outside the sink's component
SOLVERS = ("direct", "cg")


class HostLaplacian:
    """The sparse Laplacian's structure for one graph, built once: each call fills its values."""

    def __init__(self, graph):
        n, e = graph.n_nodes, graph.edges
        self.n, self.i, self.j = n, e[:, 0].astype(np.int64), e[:, 1].astype(np.int64)
        self.component = graph.component
        diag = np.arange(n)
        rows = np.concatenate([self.i, self.j, diag])
        cols = np.concatenate([self.j, self.i, diag])
        # Where each (row, col) entry lands in CSC order, found once with the entries numbered.
        probe = sp.csc_matrix((np.arange(1, len(rows) + 1, dtype=np.float64), (rows, cols)), shape=(n, n))
        self.indices, self.indptr = probe.indices, probe.indptr
        self.order = probe.data.astype(np.int64) - 1

    def solve(self, w, rhs, sink):
        """Potentials (N,) float64 of L(w) p = rhs, p[sink] = 0 (w: (E,) conductances)."""
        w = np.asarray(w, np.float64)
        off = np.where((self.i == sink) | (self.j == sink), 0.0, -w)
        diag = np.bincount(self.i, w, self.n) + np.bincount(self.j, w, self.n)
        diag = diag + np.where(self.component == self.component[sink], 0.0, LEAK)
        diag[sink] = 1.0
        entries = np.concatenate([off, off, diag])
        a = sp.csc_matrix((entries[self.order], self.indices, self.indptr), shape=(self.n, self.n))
        b = np.asarray(rhs, np.float64).copy()
        b[sink] = 0.0
        lu = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return lu.solve(b)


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
        def f(w, rhs, sink):
            return host.solve(w, rhs, int(sink)).astype(np.float32)
        return jax.pure_callback(f, out, w, rhs, sink, vmap_method="sequential")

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
    return mv, jnp.where(keep > 0, diag, 1.0)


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
