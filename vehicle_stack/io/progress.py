"""Progress of long work on stderr, never on stdout (``--json`` prints one object there).

On a terminal: a tqdm bar. Elsewhere (CI, systemd, a pipe): tqdm draws nothing
(``disable=None``), so one line every 10 % of the total or every 5 s instead, e.g.
``vehicle-stack: replay: 40 % (110,000 / 274,000 frames), 8 s``, and a last line at the
end. Work that ends within 2 s prints nothing. ``VEHICLE_STACK_PROGRESS=0`` turns it all
off, ``=lines`` gives the lines on a terminal too; ``VEHICLE_STACK_PROGRESS_S=S`` sets the
lines' period (and the silent start to at most that).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import IO, Any, TypeAlias, TypeVar

T = TypeVar("T")
DoneOf: TypeAlias = Callable[[float, float], None]  # a loop's (done, total)

EVERY_S = 5.0  # a line at least this often (non-TTY)
EVERY_FRACTION = 0.1  # ... and at every 10 % of the total
QUIET_S = 2.0  # nothing before this: short work stays silent
_active = 0  # Progress objects shown now: one inside another (a run in an experiment) is off


def _mode(stream: IO[str]) -> str:
    env = os.environ.get("VEHICLE_STACK_PROGRESS", "").strip().lower()
    if env in ("0", "off", "no", "false"):
        return "off"
    if env == "lines":
        return "lines"
    try:
        return "bar" if stream.isatty() else "lines"
    except (AttributeError, ValueError):
        return "lines"


def _env_period() -> float | None:
    try:
        value = float(os.environ.get("VEHICLE_STACK_PROGRESS_S", ""))
    except ValueError:
        return None
    return value if value > 0 else None


def _num(x: float) -> str:
    return f"{x:,.0f}" if abs(x) >= 100 or float(x).is_integer() else f"{x:,.1f}"


class Progress:
    """One piece of long work: ``update_to(n)`` (absolute) or ``advance(k)``; ``phase(text)``
    names what follows once the counted work is done (e.g. the demo's report)."""

    def __init__(
        self,
        desc: str,
        total: float | None = None,
        unit: str = "",
        stream: IO[str] | None = None,
        every_s: float | None = None,
        quiet_s: float | None = None,
    ) -> None:
        self.desc = desc
        self.total = total if total is not None and total > 0 else None
        self.unit = unit
        self.n: float = 0
        self.lines = 0  # lines printed (line mode)
        self._stream = stream if stream is not None else sys.stderr
        global _active
        self._mode = "off" if _active else _mode(self._stream)
        if self._mode != "off":
            _active += 1
        env_s = _env_period()
        self._every_s = every_s if every_s is not None else (env_s or EVERY_S)
        default_quiet = min(QUIET_S, env_s) if env_s else QUIET_S
        self._quiet_s = quiet_s if quiet_s is not None else default_quiet
        self._t0 = time.monotonic()
        self._last_line = self._t0
        self._next_fraction = EVERY_FRACTION
        self._bar: Any = None
        self._closed = False
        if self._mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total,
                desc=desc,
                unit=f" {unit}" if unit else "it",
                unit_scale=True,
                file=self._stream,
                disable=None,
                leave=True,
            )

    # -- counting --------------------------------------------------------------------
    def update_to(self, n: float, total: float | None = None) -> None:
        """``n`` done so far; ``total``: (re)set the total (known only once work began)."""
        if total is not None and total > 0 and total != self.total:
            self.total = total
            if self._bar is not None:
                self._bar.total = total
        if self._bar is not None:
            self._bar.update(n - self.n)
        self.n = n
        if self._mode == "lines":
            self._maybe_line()

    def advance(self, k: float = 1) -> None:
        self.update_to(self.n + k)

    def _maybe_line(self) -> None:
        now = time.monotonic()
        if now - self._t0 < self._quiet_s:
            return
        due = now - self._last_line >= self._every_s
        if self.total is not None and self.n / self.total >= self._next_fraction:
            due = True
        if due:
            self._line(self._status(now))

    def _status(self, now: float) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.total is not None:
            done = f"{100 * self.n / self.total:.0f} % ({_num(self.n)} / {_num(self.total)}{unit})"
        else:
            done = f"{_num(self.n)}{unit}"
        return f"{done}, {now - self._t0:.0f} s"

    def _line(self, text: str) -> None:
        if self.total is not None:
            steps = int(self.n / self.total / EVERY_FRACTION + 1e-9) + 1
            self._next_fraction = steps * EVERY_FRACTION
        self._last_line = time.monotonic()
        self.lines += 1
        print(f"vehicle-stack: {self.desc}: {text}", file=self._stream, flush=True)

    # -- after the counted work ------------------------------------------------------
    def phase(self, text: str) -> None:
        """A line naming the next step (also on a terminal: the bar is finished first)."""
        if self._mode == "off":
            return
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        print(f"vehicle-stack: {self.desc}: {text}", file=self._stream, flush=True)

    def close(self, failed: bool = False) -> None:
        """End the progress: a last "done" line (lines mode), none when the work ``failed``
        (its one-line error follows)."""
        global _active
        if self._closed:
            return
        self._closed = True
        if self._mode != "off":
            _active -= 1
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._mode == "lines" and not failed:
            elapsed = time.monotonic() - self._t0
            if self.lines or elapsed >= self._quiet_s:
                unit = f" {self.unit}" if self.unit else ""
                self._line(f"done, {_num(self.n)}{unit} in {elapsed:.1f} s")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(failed=exc_type is not None)


def runs_progress(desc: str, runs: int) -> tuple[Progress, Callable[[int], DoneOf]]:
    """A Progress over ``runs`` runs and, per run ``i``, the ``(done, total)`` callback of
    that run's own loop, counted as ``i + done / total`` runs."""
    p = Progress(desc, runs, "runs")

    def of_run(i: int) -> DoneOf:
        def update(done: float, total: float) -> None:
            p.update_to(i + (min(done / total, 1.0) if total > 0 else 0.0))

        return update

    return p, of_run


def track(items: Iterable[T], desc: str, total: float | None = None, unit: str = "") -> Iterator[T]:
    """``items``, counting each on a Progress (total: ``len(items)`` when it has one)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with Progress(desc, total, unit) as p:
        for item in items:
            yield item
            p.advance()


STATUS_S = 10.0  # record's and run's status line period (--status-s)


class StatusLine:
    """A one-line status on stderr every ``period_s`` from a thread of its own (``record``,
    ``run``: work with no end to count towards). ``line(counts_now)`` formats it; the
    caller's counters are only read (ints: no lock, nothing waits on this)."""

    def __init__(
        self,
        name: str,
        period_s: float,
        counts: Callable[[], dict[str, Any]],
        line: Callable[[dict[str, Any], dict[str, Any], float], str],
        stream: IO[str] | None = None,
    ) -> None:
        import threading

        self.name = name
        self.period_s = period_s
        self.lines = 0
        self._counts = counts
        self._line = line
        self._stream = stream if stream is not None else sys.stderr
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"status-{name}", daemon=True)

    def start(self) -> StatusLine:
        if self.period_s > 0 and _mode(self._stream) != "off":
            self._thread.start()
        return self

    def _run(self) -> None:
        last, t_last = self._counts(), time.monotonic()
        while not self._stop.wait(self.period_s):
            now, t_now = self._counts(), time.monotonic()
            text = self._line(now, last, max(t_now - t_last, 1e-9))
            print(f"vehicle-stack: {self.name}: {text}", file=self._stream, flush=True)
            self.lines += 1
            last, t_last = now, t_now

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
