"""Cut vertices (articulation points) of one robot's part of G_s, by
Tarjan's depth-first search (Hopcroft and Tarjan 1973): Rule 2 may only take
a vertex whose loss leaves its owner's tree connected, and the start bound
(``stc.bounds``) scores the parts that a vertex cuts off."""
from __future__ import annotations


def cut_vertices(members: set[int], nbr, owner: list[int], p: int, root: int | None = None
                 ) -> tuple[dict[int, list[tuple[int, int]]], list[int]]:
    """Articulation points of the graph G_s induces on ``members`` (all owned
    by p and connected), by an iterative depth-first search from ``root``.

    Returns ``(cuts, order)``: ``order`` lists the vertices in discovery
    order, and ``cuts[v]`` the ranges ``order[lo:hi]`` of the depth-first
    subtrees that hang from v (those that reach above v only through v); for
    the root, every child subtree past the first."""
    if root is None:
        root = min(members)
    # Vertices by discovery index: a depth-first subtree is the run of the
    # order from its top's index to where the order stood when it finished.
    disc = {root: 0}
    low = [0]
    order = [root]
    cuts: dict[int, list[tuple[int, int]]] = {}
    children_of_root = []
    stack = [(0, -1, iter(nbr[root]))]   # (index, parent's index, neighbours left)
    while stack:
        i, pi, it = stack[-1]
        for u in it:
            if u < 0 or owner[u] != p:
                continue
            j = disc.get(u)
            if j is None:
                j = disc[u] = len(order)
                low.append(j)
                order.append(u)
                if i == 0:
                    children_of_root.append(j)
                stack.append((j, i, iter(nbr[u])))
                break
            if j != pi and j < low[i]:
                low[i] = j
        else:
            stack.pop()
            if pi >= 0:
                if low[i] < low[pi]:
                    low[pi] = low[i]
                if pi != 0 and low[i] >= pi:
                    cuts.setdefault(order[pi], []).append((i, len(order)))
    if len(children_of_root) > 1:
        ends = children_of_root[1:] + [len(order)]
        cuts[root] = [(c, e) for c, e in zip(children_of_root, ends)][1:]
    return cuts, order
