"""A small progress bar on stderr (no dependency), throttled to a few updates a second."""

import sys
import time


class Progress:
    """Count work done and show it on one stderr line.

    Parameters
    ----------
    total : int
    desc : str
    enabled : bool
        Nothing is printed when False.

    Examples
    --------
    >>> from spacp._progress import Progress
    >>> with Progress(3, "demo", enabled=False) as bar:
    ...     for _ in range(3):
    ...         bar.update()
    >>> bar.done
    3
    """

    def __init__(self, total, desc, enabled=True, stream=None, interval=0.2):
        self.total = total
        self.desc = desc
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.interval = interval
        self.done = 0
        self._start = time.perf_counter()
        self._last = 0.0
        self._shown = -1

    def update(self, n=1):
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last >= self.interval or self.done >= self.total:
            self._last = now
            self._draw(now)

    def _draw(self, now):
        self._shown = self.done
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * 24)
        elapsed = now - self._start
        self.stream.write(f"\r{self.desc}: [{bar:<24}] {self.done}/{self.total} {elapsed:5.1f}s")
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.enabled:
            if self._shown != self.done:
                self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()
        return False
