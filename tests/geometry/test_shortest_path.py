"""The heap Dijkstra of the candidate-path search against a Bellman-Ford reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.geometry.shortest_path import NO_PREDECESSOR, dijkstra_tree


def _csr(n: int, edges: list[tuple[int, int, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edges = sorted(edges)
    indptr = np.zeros(n + 1, dtype=np.int32)
    for i, _, _ in edges:
        indptr[i + 1] += 1
    return np.cumsum(indptr).astype(np.int32), np.array([j for _, j, _ in edges], dtype=np.int32), \
        np.array([w for _, _, w in edges], dtype=float)


def _bellman_ford(n: int, edges: list[tuple[int, int, float]], root: int) -> np.ndarray:
    d = np.full(n, np.inf)
    d[root] = 0.0
    for _ in range(n):
        for i, j, w in edges:
            d[j] = min(d[j], d[i] + w)
    return d


graphs = st.integers(min_value=1, max_value=12).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1),
                       st.floats(0.0, 10.0, allow_nan=False)), max_size=40),
    st.integers(0, n - 1)))


@settings(max_examples=200, deadline=None)
@given(graphs)
def test_distances_match_bellman_ford_and_predecessors_form_shortest_paths(g) -> None:  # type: ignore[no-untyped-def]
    n, edges, root = g
    dist, pred = dijkstra_tree(*_csr(n, edges), root)
    ref = _bellman_ford(n, edges, root)
    assert np.array_equal(np.isinf(dist), np.isinf(ref))
    assert np.allclose(dist[np.isfinite(ref)], ref[np.isfinite(ref)])
    assert pred[root] == NO_PREDECESSOR
    best = {(i, j): min(w for a, b, w in edges if (a, b) == (i, j)) for i, j, _ in edges}
    for i in range(n):
        if i == root or not np.isfinite(dist[i]):
            assert i == root or pred[i] == NO_PREDECESSOR
            continue
        p = int(pred[i])
        assert np.isclose(dist[p] + best[(p, i)], dist[i])


def test_unreachable_nodes_stay_infinite() -> None:
    dist, pred = dijkstra_tree(*_csr(3, [(0, 1, 1.0)]), 0)
    assert dist.tolist() == [0.0, 1.0, np.inf] and pred.tolist() == [NO_PREDECESSOR, 0, NO_PREDECESSOR]


@pytest.mark.parametrize("w", [-1.0, float("nan"), float("inf")])
def test_negative_or_non_finite_weights_are_refused(w: float) -> None:
    with pytest.raises(ValueError, match="weights: expected finite non-negative"):
        dijkstra_tree(*_csr(2, [(0, 1, w)]), 0)


def test_root_outside_the_graph_is_refused() -> None:
    with pytest.raises(ValueError, match=r"root: expected a node index in \[0, 2\), got 5"):
        dijkstra_tree(*_csr(2, [(0, 1, 1.0)]), 5)
