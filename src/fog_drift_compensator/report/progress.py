"""Progress of a long command on stderr (``fogdc replay``)."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

__all__ = ['Progress']


class Progress:
    """Progress on stderr: a bar redrawn in place on a tty, plain periodic lines otherwise.

    Parameters
    ----------
    total : expected number of messages (None if unknown).
    stream : text stream (default ``sys.stderr``).
    min_interval_s : least time between two updates (tty 0.2 s; plain lines 2 s by default).
    """

    def __init__(self, total: int | None, stream: TextIO | None = None, label: str = 'replay',
                 min_interval_s: float | None = None) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        isatty = getattr(self.stream, 'isatty', None)
        self.tty = bool(isatty and isatty())
        self.min_interval_s = (min_interval_s if min_interval_s is not None
                               else (0.2 if self.tty else 2.0))
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self.done = 0
        self.lines = 0

    def _text(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        if self.total:
            frac = min(1.0, self.done / self.total)
            if self.tty:
                bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
                return (f'{self.label} [{bar}] {100 * frac:5.1f} % {self.done}/{self.total} msgs '
                        f'{rate / 1e3:.0f} k msg/s')
            return (f'{self.label}: {self.done}/{self.total} msgs ({100 * frac:.0f} %), '
                    f'{el:.1f} s, {rate / 1e3:.0f} k msg/s')
        return f'{self.label}: {self.done} msgs, {el:.1f} s, {rate / 1e3:.0f} k msg/s'

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self._last < self.min_interval_s:
            return
        self._last = now
        self._write()

    def _write(self) -> None:
        if self.tty:
            self.stream.write('\r' + self._text())
        else:
            self.stream.write(self._text() + '\n')
        self.stream.flush()
        self.lines += 1

    def close(self) -> None:
        self._write()
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
