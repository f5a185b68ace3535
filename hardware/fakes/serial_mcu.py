"""A pseudo-terminal standing in for the hand's microcontroller (the Flipbot-style line protocol).

FakeMicrocontroller opens a pty pair: the driver opens `port` (the slave's /dev/pts path) with pyserial
exactly as it would /dev/ttyACM0, and a thread on the master side parses each command line with the same
templates as SerialHandConfig and answers. Knobs: silent (answer nothing), refuse (answer ERR), and a
callback on every valve change.
"""

from __future__ import annotations

import os
import re
import select
import threading
import tty
from collections.abc import Callable

from hardware.hand.base import SerialHandConfig


def _pattern(template: str) -> re.Pattern[str]:
    """A command template such as 'P {kpa:.1f}' as a regex with named groups."""
    out, pos = "", 0
    for m in re.finditer(r"\{(\w+)(?::[^}]*)?\}", template):
        out += re.escape(template[pos : m.start()]) + rf"(?P<{m.group(1)}>\S+)"
        pos = m.end()
    return re.compile("^" + out + re.escape(template[pos:]) + "$")


class FakeMicrocontroller:
    """Valve board on a pty; `port` is the path to give SerialHandConfig.port."""

    def __init__(self, cfg: SerialHandConfig | None = None, firmware: str = "fake-flipbot 1.0") -> None:
        self.cfg = cfg if cfg is not None else SerialHandConfig(port="unused")
        self.firmware = firmware
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self.index_inflated = False
        self.thumb_inflated = False
        self.pressure_kpa: float | None = None
        self.lines: list[str] = []
        """Every command line received."""
        self.silent = False
        """Answer nothing (the board hung or was unplugged)."""
        self.refuse = False
        """Answer every command with an error."""
        self.on_change: Callable[[bool, bool], None] | None = None
        """Called with (index_inflated, thumb_inflated) after every open/close."""
        self._ids = {self.cfg.index_id: "index", self.cfg.thumb_id: "thumb"}
        self._commands = {
            "close": _pattern(self.cfg.close_command),
            "open": _pattern(self.cfg.open_command),
            "pressure": _pattern(self.cfg.pressure_command),
            "hello": _pattern(self.cfg.hello_command),
        }
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="fake-mcu", daemon=True)
        self._thread.start()

    def _reply(self, line: str) -> str:
        ok = self.cfg.ack_prefix
        for name, pat in self._commands.items():
            m = pat.match(line)
            if m is None:
                continue
            if name == "hello":
                return f"{ok} {self.firmware}"
            if name == "pressure":
                try:
                    self.pressure_kpa = float(m.group("kpa"))
                except ValueError:
                    return "ERR bad pressure"
                return f"{ok} {line}"
            finger = self._ids.get(m.group("finger"))
            if finger is None:
                return f"ERR unknown finger {m.group('finger')}"
            setattr(self, f"{finger}_inflated", name == "close")
            if self.on_change is not None:
                self.on_change(self.index_inflated, self.thumb_inflated)
            return f"{ok} {line}"
        return f"ERR unknown command {line!r}"

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                chunk = os.read(self._master, 1024)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = raw.decode("ascii", errors="replace").strip()
                if not line:
                    continue
                self.lines.append(line)
                if self.silent:
                    continue
                reply = "ERR refused" if self.refuse else self._reply(line)
                os.write(self._master, (reply + "\n").encode("ascii"))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> FakeMicrocontroller:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
