"""Directed communication graphs with leader access (Section 2.1, Assumption 1).

``adjacency[i, j] = a_ij > 0`` means agent i receives information from agent j (j is an
in-neighbour of i). ``pinning[i] = h_i > 0`` means agent i sees the reference directly.
Assumption 1 (every agent reachable from a pinned agent along directed edges) is checked at
construction.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class Graph:
    """Weighted digraph with pinning gains.

    Parameters
    ----------
    adjacency : array_like, shape (N, N)
        ``a_ij >= 0``; zero diagonal. Row i lists the weights of i's in-neighbours.
    pinning : array_like, shape (N,)
        ``h_i >= 0``; at least one positive.

    Attributes
    ----------
    laplacian : ndarray (N, N)
        ``L = D - A`` with ``D = diag(sum_j a_ij)``.
    in_neighbors : tuple of ndarray
        ``in_neighbors[i]`` are the j with ``a_ij > 0``, sorted.
    indptr, indices, weights : ndarray
        The same in CSR form (row i: ``indices[indptr[i]:indptr[i+1]]``), for compiled kernels.
    """

    def __init__(self, adjacency, pinning):
        a = np.array(adjacency, dtype=np.float64)
        h = np.array(pinning, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
            raise ValueError(f"adjacency must be a square (N, N) matrix with N >= 1, got shape {a.shape}")
        n = a.shape[0]
        if h.shape != (n,):
            raise ValueError(f"pinning must have shape ({n},) to match adjacency, got {h.shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(h))):
            raise ValueError("adjacency and pinning must be finite")
        if np.any(a < 0):
            i, j = np.argwhere(a < 0)[0]
            raise ValueError(f"adjacency weights must be >= 0, got a[{i},{j}] = {a[i, j]}")
        if np.any(np.diag(a) != 0):
            i = int(np.flatnonzero(np.diag(a))[0])
            raise ValueError(f"adjacency must have a zero diagonal (no self-loops), got a[{i},{i}] = {a[i, i]}")
        if np.any(h < 0):
            i = int(np.flatnonzero(h < 0)[0])
            raise ValueError(f"pinning gains must be >= 0, got h[{i}] = {h[i]}")
        unreachable = _unreachable_from_pinned(a, h)
        if unreachable:
            raise ValueError(
                "Assumption 1 violated: agent(s) "
                f"{unreachable} cannot be reached from a pinned agent (pinning > 0) along "
                "directed edges; add edges or pin them"
            )
        a.setflags(write=False)
        h.setflags(write=False)
        self.adjacency = a
        self.pinning = h
        self.n_agents = n
        self.in_degree = a.sum(axis=1)
        lap = np.diag(self.in_degree) - a
        lap.setflags(write=False)
        self.laplacian = lap
        self.in_neighbors = tuple(np.flatnonzero(a[i] > 0) for i in range(n))
        self.indptr = np.concatenate([[0], np.cumsum([len(nb) for nb in self.in_neighbors])]).astype(np.int64)
        self.indices = (np.concatenate(self.in_neighbors) if n else np.zeros(0)).astype(np.int64)
        self.weights = a[np.repeat(np.arange(n), np.diff(self.indptr)), self.indices].astype(np.float64)

    # ------------------------------------------------------------------ properties
    @property
    def n_edges(self) -> int:
        return int(self.indices.size)

    @property
    def pinned(self) -> np.ndarray:
        return self.pinning > 0

    def is_acyclic(self) -> bool:
        """True if the agent digraph has no directed cycle (errata E28: the paper needs this)."""
        indeg = (self.adjacency > 0).sum(axis=1)
        queue = deque(np.flatnonzero(indeg == 0))
        seen = 0
        out = [np.flatnonzero(self.adjacency[:, j] > 0) for j in range(self.n_agents)]
        while queue:
            j = queue.popleft()
            seen += 1
            for i in out[j]:
                indeg[i] -= 1
                if indeg[i] == 0:
                    queue.append(i)
        return seen == self.n_agents

    # ------------------------------------------------------------------ presets
    @classmethod
    def paper(cls) -> "Graph":
        """Errata E20: h = [1,0,0,0]; agent 2 <- 1, agent 3 <- 1, agent 4 <- 2 and 3 (1-based)."""
        return cls.from_edges(4, [(0, 1), (0, 2), (1, 3), (2, 3)], pinned=[0])

    @classmethod
    def chain(cls, n: int) -> "Graph":
        """Leader -> 0 -> 1 -> ... -> n-1."""
        _check_n(n)
        return cls.from_edges(n, [(k, k + 1) for k in range(n - 1)], pinned=[0])

    @classmethod
    def ring(cls, n: int) -> "Graph":
        """Directed ring 0 -> 1 -> ... -> n-1 -> 0 with agent 0 pinned (cyclic: see E28)."""
        _check_n(n, minimum=2)
        return cls.from_edges(n, [(k, (k + 1) % n) for k in range(n)], pinned=[0])

    @classmethod
    def star(cls, n: int) -> "Graph":
        """Agent 0 pinned; every other agent receives from agent 0."""
        _check_n(n)
        return cls.from_edges(n, [(0, k) for k in range(1, n)], pinned=[0])

    @classmethod
    def random(cls, n: int, rng, mean_in_degree: float = 2.0, acyclic: bool = True,
               n_pinned: int = 1) -> "Graph":
        """Seeded random digraph that contains a spanning tree rooted at a pinned agent.

        A random spanning tree (each agent k > 0 receives from one earlier agent of a random
        order) is completed with extra random edges up to ``mean_in_degree`` on average. With
        ``acyclic=True`` extra edges only go forward in that order, so the graph is a DAG.
        ``rng`` is a ``numpy.random.Generator`` or an int seed.
        """
        _check_n(n)
        if not 1.0 <= mean_in_degree <= max(n - 1, 1):
            raise ValueError(f"mean_in_degree must be in [1, {max(n - 1, 1)}], got {mean_in_degree}")
        if not 1 <= n_pinned <= n:
            raise ValueError(f"n_pinned must be in [1, {n}], got {n_pinned}")
        rng = np.random.default_rng(rng)
        order = rng.permutation(n)
        edges = {(int(order[rng.integers(0, k)]), int(order[k])) for k in range(1, n)}
        target = int(round(mean_in_degree * n)) - (n - 1)
        tries = 0
        while target > 0 and tries < 20 * n * max(mean_in_degree, 1):
            tries += 1
            p, q = rng.integers(0, n, size=2)
            if p == q:
                continue
            if acyclic and p > q:
                p, q = q, p
            e = (int(order[p]), int(order[q]))
            if e not in edges:
                edges.add(e)
                target -= 1
        pinned = [int(order[0])] + [int(v) for v in rng.choice(order[1:], n_pinned - 1, replace=False)] if n > 1 else [int(order[0])]
        return cls.from_edges(n, sorted(edges), pinned=pinned)

    @classmethod
    def from_edges(cls, n: int, edges, pinned, weights=None, pinning_gain: float = 1.0) -> "Graph":
        """Build from directed edges ``(j, i)`` meaning information flows from j to i.

        ``pinned`` lists the agents with ``h_i = pinning_gain``; ``weights`` (optional) gives
        ``a_ij`` per edge (default 1, binary weights as in the paper).
        """
        _check_n(n)
        edges = list(edges)
        w = np.ones(len(edges)) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (len(edges),):
            raise ValueError(f"weights must have one entry per edge ({len(edges)}), got shape {w.shape}")
        a = np.zeros((n, n))
        for (j, i), wij in zip(edges, w):
            if not (0 <= i < n and 0 <= j < n):
                raise ValueError(f"edge ({j}, {i}) names an agent outside [0, {n - 1}]")
            a[i, j] = wij
        h = np.zeros(n)
        for i in pinned:
            if not 0 <= i < n:
                raise ValueError(f"pinned agent {i} outside [0, {n - 1}]")
            h[i] = pinning_gain
        return cls(a, h)

    # ------------------------------------------------------------------ serialization
    def to_dict(self) -> dict:
        return {"adjacency": self.adjacency.tolist(), "pinning": self.pinning.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Graph":
        unknown = set(d) - {"adjacency", "pinning"}
        if unknown:
            raise ValueError(f"unknown Graph keys {sorted(unknown)}; allowed: adjacency, pinning")
        return cls(d["adjacency"], d["pinning"])

    def __eq__(self, other):
        return (isinstance(other, Graph) and np.array_equal(self.adjacency, other.adjacency)
                and np.array_equal(self.pinning, other.pinning))

    def __hash__(self):
        return hash((self.adjacency.tobytes(), self.pinning.tobytes()))

    def __repr__(self):
        return f"Graph(n_agents={self.n_agents}, n_edges={self.n_edges}, pinned={np.flatnonzero(self.pinned).tolist()})"


def _check_n(n, minimum=1):
    if not isinstance(n, (int, np.integer)) or n < minimum:
        raise ValueError(f"number of agents n must be an integer >= {minimum}, got {n!r}")


def _unreachable_from_pinned(a: np.ndarray, h: np.ndarray) -> list[int]:
    n = a.shape[0]
    reached = h > 0
    queue = deque(np.flatnonzero(reached))
    while queue:
        j = queue.popleft()
        for i in np.flatnonzero(a[:, j] > 0):  # j -> i
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return [int(i) for i in np.flatnonzero(~reached)]
