"""Single-source Dijkstra over a graph in compressed sparse rows, with a binary heap.

The candidate-path grid search (`goal.py`) grows one shortest-path tree per scene; this
replaces scipy's `csgraph.dijkstra` so that the server's install needs no scipy. Same
contract: `dist[i]` is the length of a shortest path from `root` to node i (inf when
unreachable) and `pred[i]` the node before i on it (-9999 for the root and unreachable
nodes, scipy's convention). Edge weights must be non-negative and finite.

Graph layout (CSR, rows are nodes): the out-edges of node i are
`indices[indptr[i]:indptr[i + 1]]` with lengths `weights[indptr[i]:indptr[i + 1]]`.
Deterministic: ties are broken by node index.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

#: scipy.sparse.csgraph's marker for "no predecessor".
NO_PREDECESSOR = -9999


def dijkstra_tree(indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                  root: int) -> tuple[np.ndarray, np.ndarray]:
    """Shortest-path distances and predecessors from `root` (see the module docstring)."""
    n = len(indptr) - 1
    if not 0 <= root < n:
        raise ValueError(f"root: expected a node index in [0, {n}), got {root}")
    if len(weights) and not (np.all(np.isfinite(weights)) and float(np.min(weights)) >= 0.0):
        raise ValueError("weights: expected finite non-negative edge lengths")
    # Python lists: indexing them in the loop is several times faster than numpy scalars.
    ptr = indptr.tolist()
    nbr = indices.tolist()
    w = weights.tolist()
    inf = math.inf
    dist = [inf] * n
    pred = [NO_PREDECESSOR] * n
    done = [False] * n
    dist[root] = 0.0
    heap: list[tuple[float, int]] = [(0.0, root)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        d, i = pop(heap)
        if done[i]:
            continue
        done[i] = True
        for e in range(ptr[i], ptr[i + 1]):
            j = nbr[e]
            nd = d + w[e]
            if nd < dist[j]:
                dist[j] = nd
                pred[j] = i
                push(heap, (nd, j))
    return np.array(dist, dtype=float), np.array(pred, dtype=np.int32)


__all__ = ["NO_PREDECESSOR", "dijkstra_tree"]
