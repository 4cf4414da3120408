"""A small progress bar (no dependency) that fits where it runs.

- In a terminal: one stderr line redrawn in place, a few times a second.
- In a Jupyter notebook: one output per stage, updated in place (IPython's display with a
  display id), not a new output for every redraw.
- In a log file or a pipe (stderr not a terminal): a handful of whole lines per stage, at
  every quarter of the work and at its end, without carriage returns.
"""

import sys
import time

_LOG_STEPS = 4  # lines a stage writes to a log: at 25%, 50%, 75% and 100%


def _where(stream):
    """"terminal", "notebook" or "log": where ``stream`` shows its text."""
    if type(stream).__module__.startswith("ipykernel"):
        return "notebook"
    isatty = getattr(stream, "isatty", None)
    try:
        return "terminal" if isatty is not None and isatty() else "log"
    except ValueError:  # a closed stream
        return "log"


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
        self._mode = _where(self.stream) if enabled else None
        self._logged = 0  # quarters written to a log
        self._handle = None  # the notebook's display

    def update(self, n=1):
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if self._mode == "log":
            step = _LOG_STEPS * self.done // self.total if self.total else _LOG_STEPS
            if step > self._logged:
                self._logged = step
                self._draw(now)
        elif now - self._last >= self.interval or self.done >= self.total:
            self._last = now
            self._draw(now)

    def _text(self, now):
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * 24)
        return f"{self.desc}: [{bar:<24}] {self.done}/{self.total} {now - self._start:5.1f}s"

    def _draw(self, now):
        self._shown = self.done
        text = self._text(now)
        if self._mode == "notebook":
            from IPython.display import display  # optional: only inside Jupyter

            if self._handle is None:
                self._handle = display({"text/plain": text}, raw=True, display_id=True)
            else:
                self._handle.update({"text/plain": text}, raw=True)
            return
        if self._mode == "log":
            self.stream.write(text + "\n")
        else:
            self.stream.write("\r" + text)
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.enabled:
            if self._shown != self.done:
                self._draw(time.perf_counter())
            if self._mode == "terminal":
                self.stream.write("\n")
                self.stream.flush()
        return False
