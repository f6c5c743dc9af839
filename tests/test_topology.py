import numpy as np
import pytest

from mas_quant_env.topology import Graph


def test_paper_graph_errata_e20():
    g = Graph.paper()
    assert g.n_agents == 4 and g.n_edges == 4
    np.testing.assert_array_equal(g.pinning, [1, 0, 0, 0])
    assert [nb.tolist() for nb in g.in_neighbors] == [[], [0], [0], [1, 2]]
    np.testing.assert_array_equal(g.laplacian.sum(axis=1), 0)
    assert g.is_acyclic()


def test_csr_matches_dense():
    g = Graph.random(12, 3, mean_in_degree=2.5)
    dense = np.zeros((12, 12))
    for i in range(12):
        sl = slice(g.indptr[i], g.indptr[i + 1])
        dense[i, g.indices[sl]] = g.weights[sl]
    np.testing.assert_array_equal(dense, g.adjacency)


@pytest.mark.parametrize(
    "make, acyclic", [(lambda: Graph.chain(5), True), (lambda: Graph.star(5), True), (lambda: Graph.ring(5), False)]
)
def test_presets(make, acyclic):
    g = make()
    assert g.n_agents == 5 and g.is_acyclic() == acyclic


@pytest.mark.parametrize("seed", range(20))
def test_random_graph_has_spanning_tree(seed):
    g = Graph.random(15, seed, mean_in_degree=2.0)  # the constructor checks Assumption 1
    assert g.is_acyclic()
    assert g.n_edges >= 14
    assert Graph.random(15, seed, mean_in_degree=2.0) == g  # seeded


def test_random_cyclic_allowed():
    cyclic = [Graph.random(8, s, mean_in_degree=3.0, acyclic=False).is_acyclic() for s in range(20)]
    assert not all(cyclic)


def test_unreachable_agent_named():
    a = np.zeros((3, 3))
    a[1, 0] = 1.0  # 0 -> 1; agent 2 isolated
    with pytest.raises(ValueError, match=r"Assumption 1.*\[2\]"):
        Graph(a, [1, 0, 0])
    with pytest.raises(ValueError, match=r"Assumption 1"):
        Graph(a, [0, 0, 0])


@pytest.mark.parametrize(
    "adj, pin, msg",
    [
        (np.zeros((2, 3)), [1, 0], "square"),
        (np.zeros((2, 2)), [1, 0, 0], "pinning must have shape"),
        ([[0, -1], [1, 0]], [1, 1], ">= 0"),
        ([[1, 0], [1, 0]], [1, 0], "self-loop"),
        ([[0, 0], [1, 0]], [-1, 0], "pinning gains"),
        ([[0, 0], [np.nan, 0]], [1, 0], "finite"),
    ],
)
def test_validation_errors(adj, pin, msg):
    with pytest.raises(ValueError, match=msg):
        Graph(adj, pin)


def test_from_edges_weights_and_dict_round_trip():
    g = Graph.from_edges(3, [(0, 1), (1, 2)], pinned=[0], weights=[0.5, 2.0], pinning_gain=3.0)
    assert g.adjacency[1, 0] == 0.5 and g.adjacency[2, 1] == 2.0 and g.pinning[0] == 3.0
    assert Graph.from_dict(g.to_dict()) == g
    with pytest.raises(ValueError, match="outside"):
        Graph.from_edges(3, [(0, 3)], pinned=[0])
    with pytest.raises(ValueError, match="unknown Graph keys"):
        Graph.from_dict({**g.to_dict(), "nodes": 3})
