"""CUDA-graph capture of the inner loop (as in Warp's examples), shared by the steppers."""

from __future__ import annotations

from collections.abc import Callable, Hashable

import warp as wp

__all__ = ["GraphCache"]


class GraphCache:
    """``run(key, body)`` calls ``body()``; on CUDA the first call of each ``key`` captures it
    as a CUDA graph and later calls replay that graph (the body must launch only device work
    on the same arrays each time). ``use_graph=False`` (or a CPU device) runs it eagerly."""

    def __init__(self, device: wp.context.Device, use_graph: bool | None = None):
        self.device = device
        self.use_graph = device.is_cuda if use_graph is None else bool(use_graph)
        self._graphs: dict[Hashable, object] = {}

    def run(self, key: Hashable, body: Callable[[], None]) -> None:
        if not self.use_graph:
            body()
            return
        graph = self._graphs.get(key)
        if graph is None:
            with wp.ScopedCapture(self.device) as capture:
                body()
            graph = self._graphs[key] = capture.graph
        wp.capture_launch(graph)
