"""How many plates and muscles one fish may have: the sizes of the fused kernel's local arrays.

One home for the two numbers that the kernels (:mod:`.integrate`, :mod:`.substep`) allocate by
and that the host checks against (the scene check, :mod:`warpfish.scene`; the solver,
:mod:`warpfish.solver`). This module has no kernel and does not import Warp, so the scene layer
can read it without loading Warp.
"""

from __future__ import annotations

__all__ = ["MUSCLE_CAPACITY", "PLATE_CAPACITY"]

PLATE_CAPACITY = 16
"""Most plates per fish the fused kernel holds in local arrays (the paper's fish has 12)."""
MUSCLE_CAPACITY = 16
"""Most muscles per fish (the paper's fish has 8)."""
