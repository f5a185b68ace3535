"""Reset actions for cells whose recycler is not driven by the cell itself: a digital output, an HTTP call, a
program, or a person. Each runs in its own thread so that a slow mechanism never blocks a reward query."""

from __future__ import annotations

import json
import logging
import subprocess
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field

from reward.config import ResetAction

log = logging.getLogger("ltdom.reward.reset")


def perform(action: ResetAction, cell_id: str, stack_id: str) -> tuple[bool, str]:
    """Run one reset action to completion: (restored, what happened)."""
    try:
        if action.kind == "cell":
            return True, "the cell's own recycler restores the stack"
        if action.kind == "digital_output":
            assert action.path is not None
            action.path.write_text("1\n")
            time.sleep(action.pulse_s)
            action.path.write_text("0\n")
            return True, f"pulsed {action.path} for {action.pulse_s} s"
        if action.kind == "http":
            assert action.url is not None
            body = json.dumps({"cell_id": cell_id, "stack_id": stack_id}).encode()
            req = urllib.request.Request(action.url, data=body, headers={"Content-Type": "application/json"})
            with urllib.request.urlopen(req, timeout=action.timeout_s) as resp:
                status = int(resp.status)
            return 200 <= status < 300, f"POST {action.url}: HTTP {status}"
        if action.kind == "command":
            assert action.argv is not None
            proc = subprocess.run(
                [*action.argv, cell_id, stack_id], capture_output=True, text=True, timeout=action.timeout_s
            )
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
            return proc.returncode == 0, f"{action.argv[0]} exited {proc.returncode} {tail[0]}".strip()
        log.warning(
            "cell %s: stack %s is used up. Put every layer back (first layer on top); the cell checks by itself.",
            cell_id,
            stack_id,
        )
        return True, "operator asked to restore the stack"
    except subprocess.TimeoutExpired:
        return False, f"{action.kind} reset timed out after {action.timeout_s} s"
    except (OSError, urllib.error.URLError, ValueError) as exc:
        return False, f"{action.kind} reset failed: {exc}"


@dataclass
class _Job:
    thread: threading.Thread
    result: tuple[bool, str] | None = None
    started: float = field(default_factory=time.time)


class ResetRunner:
    """At most one running action per cell; the service polls its outcome at each reset check."""

    def __init__(self) -> None:
        self._jobs: dict[str, _Job] = {}
        self._lock = threading.Lock()

    def start(self, action: ResetAction, cell_id: str, stack_id: str) -> None:
        with self._lock:
            job = self._jobs.get(cell_id)
            if job is not None and job.result is None:
                return  # already running

            def run(j: list[_Job]) -> None:
                res = perform(action, cell_id, stack_id)
                log.info("cell %s reset action: %s", cell_id, res[1])
                j[0].result = res

            holder: list[_Job] = []
            t = threading.Thread(target=run, args=(holder,), name=f"reset-{cell_id}", daemon=True)
            holder.append(_Job(t))
            self._jobs[cell_id] = holder[0]
            t.start()

    def status(self, cell_id: str) -> tuple[bool, str] | None:
        """None while running (or never started); else the outcome of the last action."""
        with self._lock:
            job = self._jobs.get(cell_id)
        if job is None:
            return (True, "no reset action")
        return job.result

    def forget(self, cell_id: str) -> None:
        with self._lock:
            self._jobs.pop(cell_id, None)
