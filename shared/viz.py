"""Rerun recordings: one stream per process, all sharing the run's recording id so the viewer merges them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr


class Recorder:
    """A Rerun stream writing to a .rrd file, or a silent no-op when no file is configured."""

    def __init__(self, name: str, recording_id: str, path: str | Path | None) -> None:
        self.path = None if path is None else Path(path)
        self.stream: rr.RecordingStream | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.stream = rr.RecordingStream("ltdom", recording_id=recording_id)
            self.stream.save(str(self.path))
            self.stream.send_property("process", rr.AnyValues(name=name))

    def set_time(self, timeline: str, sequence: int) -> None:
        if self.stream is not None:
            self.stream.set_time(timeline, sequence=sequence)

    def log(self, entity: str, archetype: Any) -> None:
        if self.stream is not None:
            self.stream.log(entity, archetype)

    def scalar(self, entity: str, value: float) -> None:
        if self.stream is not None:
            self.stream.log(entity, rr.Scalars(np.array([value], dtype=np.float64)))

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()
