"""Running a service in the foreground: signals set a stop event, start-up failures are one line."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from shared.config import ConfigError, StrictModel, load_config

M = TypeVar("M", bound=StrictModel)


def setup_logging(name: str) -> None:
    level = os.environ.get("LTDOM_LOG_LEVEL", "INFO").upper()
    logging.basicConfig(
        level=level, format=f"%(asctime)s {name} %(levelname)s %(name)s: %(message)s", stream=sys.stderr
    )


def serve(name: str, cls: type[M], config: Path | None, main: Callable[[M, threading.Event], None]) -> None:
    """Load and validate the config, install SIGTERM/SIGINT handlers and run ``main`` until stopped."""
    setup_logging(name)
    try:
        cfg = load_config(cls, config)
    except ConfigError as exc:
        print(f"ltdom {name}: cannot start: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    stop = threading.Event()

    def _stop(signum: int, _frame: object) -> None:
        logging.getLogger("ltdom").info("%s: signal %d, stopping", name, signum)
        stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        main(cfg, stop)
    except ConfigError as exc:
        print(f"ltdom {name}: cannot start: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except Exception as exc:
        logging.getLogger("ltdom").debug("%s failed", name, exc_info=True)
        print(f"ltdom {name}: stopped: {type(exc).__name__}: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
