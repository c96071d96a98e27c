"""Plain-text maps: '.' free, '#' or '@' blocked, one row per line.

The row-to-array helper here is shared with the MovingAI reader, so both
formats report bad characters and ragged rows the same way.
"""
from __future__ import annotations

import numpy as np

from stc.errors import InputError

TEXT_FREE = "."
TEXT_BLOCKED = "#@"


def split_lines(text: str) -> list[str]:
    """Lines without their '\\n' / '\\r\\n' endings, trailing blank lines dropped."""
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def rows_to_free(rows: list[tuple[int, str]], path: str, free_chars: str,
                 blocked_chars: str, width: int | None = None) -> np.ndarray:
    """Turn numbered text rows into the bool ``free`` array.

    ``rows`` holds (1-based line number, text) pairs.  Every row must have
    ``width`` cells (or as many as the first row); every character must be
    one of ``free_chars`` or ``blocked_chars``.
    """
    allowed = set(free_chars) | set(blocked_chars)
    # Lookup table over byte values: allowed characters are all ASCII.
    lut = np.zeros(128, dtype=bool)
    for ch in free_chars:
        lut[ord(ch)] = True
    expected = width if width is not None else (len(rows[0][1]) if rows else 0)
    out = np.zeros((len(rows), expected), dtype=bool)
    for i, (line_no, row) in enumerate(rows):
        if not set(row) <= allowed:
            col = next(j for j, ch in enumerate(row) if ch not in allowed)
            raise InputError(f"{path}:{line_no}:{col + 1}: unknown character {row[col]!r}")
        if len(row) != expected:
            raise InputError(f"{path}:{line_no}: row has {len(row)} cells, expected {expected}")
        out[i] = lut[np.frombuffer(row.encode("ascii"), dtype=np.uint8)]
    return out


def parse_text(text: str, path: str) -> np.ndarray:
    """Parse a plain-text map; returns ``free`` (True = free, row 0 = top)."""
    lines = split_lines(text)
    # Trailing spaces are invisible in an editor, so they are not cells.
    rows = [(n, ln.rstrip(" \t")) for n, ln in enumerate(lines, start=1)]
    while rows and not rows[0][1]:
        rows.pop(0)  # leading blank lines, like trailing ones, are not rows
    if not rows:
        raise InputError(f"{path}: map is empty")
    free = rows_to_free(rows, path, TEXT_FREE, TEXT_BLOCKED)
    if not free.any():
        raise InputError(f"{path}: map has no free cell")
    return free
