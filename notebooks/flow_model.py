# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The flow model: a path from a tube network, and its exact gradients
#
# Tero's adaptive tube network (`physarum_jax.flow`) on a generated maze with loops: the
# conductivities wither everywhere but on one route, which the readout follows from the start.
# Then `jax.grad` of the network's dissipation after a few steps, with respect to the exponent
# `mu` and to one cell's cost, beside central finite differences.  Set `PHYSARUM_SMOKE=1` for a
# smaller maze (CI does).

# %%
from _common import SMOKE
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from physarum_jax.flow import FlowModel, build_graph, make_flow_params, reading
from physarum_jax.model.arena import WALL
from physarum_jax.planner.generate import generate
from physarum_jax.stats.octile import octile_length

free = generate("loops", 3, (96, 144) if SMOKE else (160, 240)) != WALL
g = build_graph(free)
(sy, sx), (gy, gx) = np.argwhere(free)[0], np.argwhere(free)[-1]
src, snk = g.node_at(sx, sy), g.node_at(gx, gy)
model = FlowModel(g)
p = make_flow_params(g)
state = model.init(p, src, snk, jax.random.key(0))
run = jax.jit(lambda s: jax.lax.fori_loop(0, 60, lambda _, x: model.step(x, p), s))
state = run(state)
r = reading(g, g.length, np.asarray(state.conductivity), np.asarray(state.flux), src, snk)
optimum = octile_length(free, (sx, sy), (gx, gy))
print(f"nodes {g.n_nodes}, edges {g.n_edges}; single path: {r['single_path']}, "
      f"octile ratio after 60 steps: {r['path_length'] / optimum:.6f}")

# %%
d = g.edge_grid(np.asarray(state.conductivity))
fig, ax = plt.subplots(figsize=(7, 4.5))
ax.imshow(np.where(free, np.log10(np.maximum(d, 1e-12)), np.nan), cmap="magma", vmin=-12, vmax=0)
ys, xs = g.cells[r["nodes"]].T
ax.plot(xs, ys, "c-", lw=1)
ax.set_title("log10 D after 60 steps, and the path read from the flux")
ax.axis("off")
plt.show()

# %% [markdown]
# The gradient of a smooth reading of the network after K steps.  The Kirchhoff solve runs on
# the host (a sparse LU through `jax.pure_callback`), and its custom VJP solves the adjoint
# system, so the gradient is exact, not a surrogate.

# %%
def dissipation(mu, cost, k=4):
    q = p.__class__(**{**p.__dict__, "mu": mu, "cost": cost})
    s = model.init(q, src, snk, jax.random.key(0))
    for _ in range(k):
        s = model.step(s, q)
    return model.dissipation(model.step(s, q), q)


mu, cost = jnp.float32(2.0), jnp.ones(g.n_nodes, jnp.float32)
g_mu, g_cost = jax.grad(dissipation, argnums=(0, 1))(mu, cost)
eps = 1e-2
node = src + 1
fd_mu = (dissipation(mu + eps, cost) - dissipation(mu - eps, cost)) / (2 * eps)
e = jnp.zeros_like(cost).at[node].set(eps)
fd_cost = (dissipation(mu, cost + e) - dissipation(mu, cost - e)) / (2 * eps)
print(f"d/dmu:   grad {float(g_mu):.6g}, finite differences {float(fd_mu):.6g}")
print(f"d/dcost: grad {float(g_cost[node]):.6g}, finite differences {float(fd_cost):.6g}")
print(f"gradient agrees: {bool(np.isclose(g_mu, fd_mu, rtol=1e-3) and np.isclose(g_cost[node], fd_cost, rtol=1e-3))}")
