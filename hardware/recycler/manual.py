"""Manual recycling: the cell asks an operator to restack the layers and waits."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from hardware.recycler.base import ManualRecyclerConfig

log = logging.getLogger(__name__)


class ManualRecycler:
    """reset() logs a request to restack, waits wait_s, then tells the scene the stack is whole again."""

    def __init__(
        self,
        cfg: ManualRecyclerConfig,
        on_restacked: Callable[[], None] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.cfg = cfg
        self.on_restacked = on_restacked
        self._sleep = sleep

    def reset(self) -> None:
        log.warning("recycler: restack the layers now; continuing in %.0f s", self.cfg.wait_s)
        self._sleep(self.cfg.wait_s)
        if self.on_restacked is not None:
            self.on_restacked()

    def close(self) -> None:
        pass
