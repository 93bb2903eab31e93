"""``--fish 0,2,5-9``: a selection of fish indices, checked against the fish there are."""

from __future__ import annotations

import numpy as np

from .errors import UsageError

__all__ = ["parse_fish_selection"]


def parse_fish_selection(text: str | None, fish_count: int, flag: str = "--fish") -> np.ndarray:
    """``"0,2,5-9"`` -> the sorted fish indices [k]; None or "all" -> every fish. Each index
    and range end must lie in ``0..fish_count-1`` and a range must run upwards, else
    :class:`~warpfish.errors.UsageError` naming ``flag`` and the part at fault (checked before
    a range is expanded, so no selection can ask for more indices than there are fish)."""
    if text is None or text.strip() == "all":
        return np.arange(fish_count)
    last = fish_count - 1
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo_text, dash, hi_text = part.partition("-")
        try:
            lo = int(lo_text)
            hi = int(hi_text) if dash else lo
        except ValueError:
            raise UsageError(f"{flag} {text!r}: {part!r} is not an index or a range like 5-9") from None
        if min(lo, hi) < 0 or max(lo, hi) > last:
            raise UsageError(f"{flag} {text!r}: {part} is outside the fish there are, 0..{last}")
        if lo > hi:
            raise UsageError(f"{flag} {text!r}: the range {part} runs backwards (write {hi}-{lo})")
        out.update(range(lo, hi + 1))
    return np.asarray(sorted(out), dtype=np.int64)
