"""The ring of eight vertices round a vertex of G_s, and the quick test
whether a vertex set's vertices next to y stay joined without y."""
from __future__ import annotations


def ring_of(nbr: list[tuple[int, int, int, int]], ny: tuple[int, int, int, int]) -> tuple[int, ...]:
    """The vertices round y (neighbours ``ny``): side, corner, side, ... from
    side 0, -1 for none; a corner only where both its sides reach it."""
    ring = []
    for d in range(4):
        s = ny[d]
        s2 = ny[(d + 1) % 4]
        c = nbr[s][(d + 1) % 4] if s >= 0 else -1
        ring.append(s)
        ring.append(c if c >= 0 and s2 >= 0 and nbr[c][(d + 2) % 4] == s2 else -1)
    return tuple(ring)


def _arc_joined(m: int) -> bool:
    """Are the sides set in the 8-bit ring mask m (bit i: ring position i,
    sides at even positions) all on one arc of set positions?"""
    if m == 255:
        return True
    owned = [m >> i & 1 for i in range(8)]
    start = owned.index(0)
    arc, sides = 0, set()
    for i in range(1, 9):
        j = (start + i) % 8
        if not owned[j]:
            arc += 1
        elif j % 2 == 0:
            sides.add(arc)
    return len(sides) <= 1


_JOINED = tuple(_arc_joined(m) for m in range(256))


def joined_round(owner, ring: tuple[int, ...], p: int) -> bool:
    """Are y's neighbours owned by p all on one arc of p's vertices in the
    ring round y (``ring``: GraphTables.ring[y])?  Then they stay joined
    without y.  One table look-up per ring pattern."""
    m, bit = 0, 1
    for r in ring:
        if r >= 0 and owner[r] == p:
            m |= bit
        bit <<= 1
    return _JOINED[m]
