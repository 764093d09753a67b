"""Counter-based per-agent random numbers.

One threefry call per step draws a few 32-bit seeds from the step key; every per-agent
number is then a keyed hash of the agent's persistent id (State.agents.ids), never of its slot, so
the slot order carries no meaning and a batch may be re-packed into fewer slots between
chunks (batch.py) without changing any result.  The hash is a bijection of the id for a
fixed seed, and live ids are distinct (below 2**31, see population.divide), so per-agent
priorities drawn this way are distinct: ties are impossible, which the claim kernels rely on.
(This is what keeps RNG off the hot path: threefry for every agent and every stream cost more
than the rest of a step on CPU.)
"""
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

_GOLDEN = 0x9E3779B9


def lowbias32(x):
    """Wellons' lowbias32 integer hash: a bijection on uint32 with low bias."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def seeds(key, n):
    """(n,) uint32 seeds from a JAX key: one threefry call."""
    return jax.random.bits(key, (n,), jnp.uint32)


class Draws(NamedTuple):
    """The step's random streams, one uint32 seed each (per-agent numbers are hashes of them)."""

    claim: jax.Array       # claim priorities: the motor stage's random order
    turn: jax.Array        # new headings of agents that could not move
    rule: jax.Array        # sensory stage: random side or not (random_side)
    side: jax.Array        # sensory stage: which side
    div_pick: jax.Array    # division: which empty neighbour
    div_claim: jax.Array   # division: parents' claim priorities
    div_child: jax.Array   # division: children's offsets and headings
    removal: jax.Array     # removal: the order agents are judged in


def draws(key) -> Draws:
    return Draws(*seeds(key, len(Draws._fields)))


def hash_bits(seed, idx):
    """uint32 hash of integer array ``idx`` under ``seed``; bijective in ``idx``."""
    x = idx.astype(jnp.uint32) * jnp.uint32(_GOLDEN) ^ seed
    return lowbias32(lowbias32(x) + seed)


# Agent ids live below this; ``priorities`` uses the ids above it as spares.
MAX_SEEDS = 100_000   # seeds one run/plan/reproduce command takes (its seed list is built on the host)
ID_LIMIT = np.uint32(1 << 31)


def agent_bits(seed, ids):
    """(C,) uint32 values, one per agent, from its id: distinct for distinct ids."""
    return hash_bits(seed, ids)


# The top uint32: the claims' "no proposal" fill value, which no priority equals.
NO_PRIORITY = np.uint32(np.iinfo(np.uint32).max)


def priorities(seed, ids):
    """(C,) claim priorities, distinct for distinct ids (all below ID_LIMIT), none equal to
    2**32 - 1 (the claim's "no proposal" fill value): the one id that would hash to it takes
    the hash of ``id + ID_LIMIT`` instead, which no agent's id is."""
    bits = agent_bits(seed, ids)
    return jnp.where(bits == NO_PRIORITY, hash_bits(seed, ids | ID_LIMIT), bits)


def streams(seed, ids, k):
    """(k, C) uint32: ``k`` independent per-agent values from one seed (sub-seeds hashed from it)."""
    subs = hash_bits(seed, jnp.arange(k, dtype=jnp.uint32) | ID_LIMIT)
    return jnp.stack([hash_bits(subs[j], ids) for j in range(k)])


def to_uniform(bits):
    """uint32 -> float32 in [0, 1) with 24 bits of resolution."""
    return (bits >> 8).astype(jnp.float32) * jnp.float32(2.0 ** -24)


_N_DIRECTIONS = 4096


@functools.cache
def direction_table():
    """(cos, sin) of the 4096 equally spaced headings, numpy float32 (4096,) each, computed
    once by XLA's own cos and sin (numpy's differ in the last bit of some entries).  Kept as
    constants: computed in the step, XLA fuses the cos and sin into the gather that reads the
    table and evaluates them per agent."""
    with jax.ensure_compile_time_eval():
        angles = (jnp.arange(_N_DIRECTIONS, dtype=jnp.float32) + 0.5) * (2 * jnp.pi / _N_DIRECTIONS)
        return np.asarray(jnp.cos(angles)), np.asarray(jnp.sin(angles))


def random_directions(bits):
    """(2, C) float32 unit vectors, uniform over 4096 equally spaced headings (0.09 deg apart).

    A table lookup: XLA:CPU's cos/sin cost more than the rest of the motor stage."""
    i = bits >> jnp.uint32(32 - 12)
    cos, sin = direction_table()
    return jnp.stack([jnp.asarray(cos)[i], jnp.asarray(sin)[i]])
