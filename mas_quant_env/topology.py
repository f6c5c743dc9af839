"""Directed communication graphs with leader access (Section 2.1, Assumption 1).

``adjacency[i, j] = a_ij > 0`` means agent i receives information from agent j (j is an
in-neighbour of i). ``pinning[i] = h_i > 0`` means agent i sees the reference directly.
Assumption 1 (every agent reachable from a pinned agent along directed edges) is checked at
construction.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ._checks import ConfigTypeError, boolean, integer, mapping, nbytes, num, real, real_array, sequence, show

#: most agents a Graph holds (dense (N, N) adjacency and Laplacian: 256 MiB at the limit)
MAX_AGENTS = 4096
#: largest adjacency weight a_ij and pinning gain h_i. With N <= MAX_AGENTS and
#: abs(x) <= MAX_STATE_BOUND (scenario.py) every observation entry stays below 1e26, far inside float32.
MAX_WEIGHT = 1e6


def _graph_bytes(n: int) -> int:
    return 2 * 8 * n * n  # adjacency and Laplacian, float64


class Graph:
    """Weighted digraph with pinning gains.

    Parameters
    ----------
    adjacency : array_like, shape (N, N)
        Real ``a_ij`` in ``[0, MAX_WEIGHT]``; zero diagonal; ``1 <= N <= MAX_AGENTS``. Row i
        lists the weights of i's in-neighbours.
    pinning : array_like, shape (N,)
        Real ``h_i`` in ``[0, MAX_WEIGHT]``; at least one positive.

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
        a = real_array(adjacency, "Graph adjacency")
        h = real_array(pinning, "Graph pinning")
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
            raise ValueError(f"Graph adjacency must be a square (N, N) matrix with N >= 1, got shape {a.shape}")
        n = a.shape[0]
        if n > MAX_AGENTS:
            raise ValueError(
                f"Graph adjacency must have N <= {MAX_AGENTS} agents, got N = {n} "
                f"(it would allocate {nbytes(_graph_bytes(n))})"
            )
        if h.shape != (n,):
            raise ValueError(f"Graph pinning must have shape ({n},) to match adjacency, got {h.shape}")
        for name, arr, sym in (("adjacency", a, "a"), ("pinning", h, "h")):
            bad = ~np.isfinite(arr)
            if np.any(bad):
                idx = ",".join(map(str, np.argwhere(bad)[0]))
                raise ValueError(f"Graph {name} must be finite, got {sym}[{idx}] = {arr[bad][0]}")
        if np.any(a < 0):
            i, j = np.argwhere(a < 0)[0]
            raise ValueError(f"Graph adjacency weights must be >= 0, got a[{i},{j}] = {a[i, j]}")
        if np.any(a > MAX_WEIGHT):
            i, j = np.argwhere(a > MAX_WEIGHT)[0]
            raise ValueError(
                f"Graph adjacency weights must be in [0, {num(MAX_WEIGHT)}] (MAX_WEIGHT), got a[{i},{j}] = {a[i, j]:g}"
            )
        if np.any(np.diag(a) != 0):
            i = int(np.flatnonzero(np.diag(a))[0])
            raise ValueError(f"Graph adjacency must have a zero diagonal (no self-loops), got a[{i},{i}] = {a[i, i]}")
        if np.any(h < 0):
            i = int(np.flatnonzero(h < 0)[0])
            raise ValueError(f"Graph pinning gains must be >= 0, got h[{i}] = {h[i]}")
        if np.any(h > MAX_WEIGHT):
            i = int(np.flatnonzero(h > MAX_WEIGHT)[0])
            raise ValueError(
                f"Graph pinning gains must be in [0, {num(MAX_WEIGHT)}] (MAX_WEIGHT), got h[{i}] = {h[i]:g}"
            )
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

    def depth(self) -> int:
        """Longest chain of in-neighbour hops (0 for a graph without edges); -1 if cyclic.

        Through beta_i (errata E25, E27) every hop multiplies the initial input spike by about
        abs(mu_hat_i) / c_i, so deep graphs have very large transients."""
        receives = self.adjacency > 0  # receives[i, j]: a_ij > 0, i hears j
        indeg = receives.sum(axis=1)
        depth = np.zeros(self.n_agents, dtype=np.int64)
        queue = deque(np.flatnonzero(indeg == 0))
        seen = 0
        while queue:
            j = queue.popleft()
            seen += 1
            for i in np.flatnonzero(receives[:, j]):
                depth[i] = max(depth[i], depth[j] + 1)
                indeg[i] -= 1
                if indeg[i] == 0:
                    queue.append(i)
        return int(depth.max()) if seen == self.n_agents else -1

    # ------------------------------------------------------------------ presets
    @classmethod
    def paper(cls) -> Graph:
        """Errata E20: h = [1,0,0,0]; agent 2 <- 1, agent 3 <- 1, agent 4 <- 2 and 3 (1-based)."""
        return cls.from_edges(4, [(0, 1), (0, 2), (1, 3), (2, 3)], pinned=[0])

    @classmethod
    def chain(cls, n: int) -> Graph:
        """Leader -> 0 -> 1 -> ... -> n-1."""
        _check_n(n)
        return cls.from_edges(n, [(k, k + 1) for k in range(n - 1)], pinned=[0])

    @classmethod
    def ring(cls, n: int) -> Graph:
        """Directed ring 0 -> 1 -> ... -> n-1 -> 0 with agent 0 pinned (cyclic: see E28)."""
        _check_n(n, minimum=2)
        return cls.from_edges(n, [(k, (k + 1) % n) for k in range(n)], pinned=[0])

    @classmethod
    def star(cls, n: int) -> Graph:
        """Agent 0 pinned; every other agent receives from agent 0."""
        _check_n(n)
        return cls.from_edges(n, [(0, k) for k in range(1, n)], pinned=[0])

    @classmethod
    def random(cls, n: int, rng, mean_in_degree: float = 2.0, acyclic: bool = True, n_pinned: int = 1) -> Graph:
        """Seeded random digraph that contains a spanning tree rooted at a pinned agent.

        A random spanning tree (each agent k > 0 receives from one earlier agent of a random
        order) is completed with extra random edges up to ``mean_in_degree`` on average. With
        ``acyclic=True`` extra edges only go forward in that order, so the graph is a DAG.
        ``rng`` is a ``numpy.random.Generator`` or an int seed.
        """
        n = _check_n(n)
        mean_in_degree = real(mean_in_degree, "Graph.random mean_in_degree", 1.0, max(n - 1, 1))
        acyclic = boolean(acyclic, "Graph.random acyclic")
        n_pinned = integer(n_pinned, "Graph.random n_pinned", 1, n)
        try:
            rng = np.random.default_rng(rng)
        except (TypeError, ValueError):
            raise ConfigTypeError(
                f"Graph.random rng must be a numpy Generator or an int seed >= 0, got {show(rng)}"
            ) from None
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
        pinned = (
            [int(order[0])] + [int(v) for v in rng.choice(order[1:], n_pinned - 1, replace=False)]
            if n > 1
            else [int(order[0])]
        )
        return cls.from_edges(n, sorted(edges), pinned=pinned)

    @classmethod
    def from_edges(cls, n: int, edges, pinned, weights=None, pinning_gain: float = 1.0) -> Graph:
        """Build from directed edges ``(j, i)`` meaning information flows from j to i.

        ``pinned`` lists the agents with ``h_i = pinning_gain``; ``weights`` (optional) gives
        ``a_ij`` per edge (default 1, binary weights as in the paper).
        """
        n = _check_n(n)
        edges = [_edge(e, n) for e in sequence(edges, "Graph.from_edges edges")]
        w = np.ones(len(edges)) if weights is None else real_array(weights, "Graph.from_edges weights")
        if w.shape != (len(edges),):
            raise ValueError(
                f"Graph.from_edges weights must have one entry per edge ({len(edges)}), got shape {w.shape}"
            )
        gain = real(pinning_gain, "Graph.from_edges pinning_gain", 0.0, MAX_WEIGHT, low_open=True)
        a = np.zeros((n, n))
        for (j, i), wij in zip(edges, w):
            a[i, j] = wij
        h = np.zeros(n)
        for i in sequence(pinned, "Graph.from_edges pinned"):
            i = integer(i, "Graph.from_edges pinned agent")
            if not 0 <= i < n:
                raise ValueError(f"Graph.from_edges pinned agent {i} outside [0, {n - 1}]")
            h[i] = gain
        return cls(a, h)

    # ------------------------------------------------------------------ serialization
    def to_dict(self) -> dict:
        return {"adjacency": self.adjacency.tolist(), "pinning": self.pinning.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Graph:
        """Inverse of :meth:`to_dict`: a dict with keys ``adjacency`` and ``pinning``."""
        d = mapping(d, "Graph", ("adjacency", "pinning"), required=("adjacency", "pinning"))
        return cls(d["adjacency"], d["pinning"])

    def __eq__(self, other):
        return (
            isinstance(other, Graph)
            and np.array_equal(self.adjacency, other.adjacency)
            and np.array_equal(self.pinning, other.pinning)
        )

    def __hash__(self):
        return hash((self.adjacency.tobytes(), self.pinning.tobytes()))

    def __repr__(self):
        return f"Graph(n_agents={self.n_agents}, n_edges={self.n_edges}, pinned={np.flatnonzero(self.pinned).tolist()})"


def _check_n(n, minimum=1) -> int:
    return integer(n, "number of agents n", minimum, MAX_AGENTS, memory=_graph_bytes)


def _edge(e, n: int) -> tuple[int, int]:
    """An edge ``(j, i)`` as two agent indices in ``[0, n - 1]``."""
    if isinstance(e, (str, bytes)) or not hasattr(e, "__len__") or len(e) != 2:
        raise ConfigTypeError(f"Graph.from_edges edges must be pairs (j, i) of agent indices, got {show(e)}")
    j, i = (integer(v, "Graph.from_edges edge index") for v in e)
    if not (0 <= i < n and 0 <= j < n):
        raise ValueError(f"Graph.from_edges edge ({j}, {i}) names an agent outside [0, {n - 1}]")
    return j, i


def _unreachable_from_pinned(a: np.ndarray, h: np.ndarray) -> list[int]:
    reached = h > 0
    queue = deque(np.flatnonzero(reached))
    while queue:
        j = queue.popleft()
        for i in np.flatnonzero(a[:, j] > 0):  # j -> i
            if not reached[i]:
                reached[i] = True
                queue.append(i)
    return [int(i) for i in np.flatnonzero(~reached)]
