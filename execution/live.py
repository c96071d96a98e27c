"""The live mission display (rich): covered %, robots alive, ETA, failures.

Map names and failure kinds come from users and agents: they go in as
``rich.text.Text``, never as markup, so "[bold]" in a map's name is shown
as it is.
"""
from __future__ import annotations

from rich.console import Console, Group
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from .mission import MissionTracker


def _clock(s: float | None) -> str:
    """m:ss.s under an hour (test missions last seconds), else h:mm:ss."""
    if s is None:
        return "--:--"
    s = max(0.0, s)
    if s >= 3600:
        w = round(s)
        return f"{w // 3600}:{w // 60 % 60:02d}:{w % 60:02d}"
    tenths = round(s * 10)
    return f"{tenths // 600}:{tenths % 600 / 10:04.1f}"


def mission_view(tracker: MissionTracker, now: float, name: str = "") -> Group:
    """One renderable of the mission at mission time ``now``."""
    frac = tracker.covered_fraction
    alive, n = len(tracker.alive), len(tracker.robots)
    eta = tracker.eta(now)
    t = Table.grid(padding=(0, 2))
    t.add_column(justify="left")
    t.add_column(justify="left")
    title = Text("mission ")
    title.append(Text(name, style="bold"))
    t.add_row(title, Text(f"t = {_clock(now)}"))
    bar = Table.grid(padding=(0, 1))
    bar.add_row(ProgressBar(total=1.0, completed=frac, width=30),
                Text(f"{100 * frac:5.1f} % covered "
                     f"({tracker.covered_count}/{tracker.reachable} cells)"))
    t.add_row(Text("coverage"), bar)
    t.add_row(Text("robots alive"), Text(f"{alive}/{n}"))
    left = None if eta is None else max(0.0, eta - now)
    t.add_row(Text("ETA"), Text(f"{_clock(left)} left (mission t = {_clock(eta)})"
                                if eta is not None else "unknown yet"))
    parts = [t]
    if tracker.failures:
        f = tracker.failures[-1]
        line = Text(f"failures: {len(tracker.failures)}; last: robot {f.robot} ", style="red")
        line.append(Text(f.kind))
        line.append(f" at t = {f.t:.1f} s")
        parts.append(line)
    return Group(*parts)


def progress_line(tracker: MissionTracker, now: float, name: str = "") -> str:
    """The display as one plain line (a log without a terminal)."""
    eta = tracker.eta(now)
    line = (f"mission {name}: t = {_clock(now)}, {100 * tracker.covered_fraction:.1f} % covered "
            f"({tracker.covered_count}/{tracker.reachable} cells), robots alive "
            f"{len(tracker.alive)}/{len(tracker.robots)}, ETA "
            + (f"{_clock(max(0.0, eta - now))} left" if eta is not None else "unknown yet"))
    if tracker.failures:
        f = tracker.failures[-1]
        line += f"; failures: {len(tracker.failures)}, last: robot {f.robot} {f.kind} at t = {f.t:.1f} s"
    return line


class LiveView:
    """The display on a terminal, refreshed by ``update``; a no-op when
    disabled.  Without a terminal (a log, a pipe) it prints a plain line
    instead, every ``every`` seconds of mission time, at each failure and at
    the end, to ``lines`` (standard error by default)."""

    def __init__(self, enabled: bool, name: str = "", console: Console | None = None,
                 every: float = 5.0, lines=None):
        self.name = name
        self.live = None
        self.lines = None
        if not enabled:
            return
        console = console or Console()
        if not console.is_terminal:
            import sys

            self.lines = lines or sys.stderr
            self.every, self._last, self._failures, self._line = every, None, 0, None
            return
        from rich.live import Live

        self.live = Live(console=console, transient=True, auto_refresh=False)
        self.live.start()

    def update(self, tracker: MissionTracker, now: float) -> None:
        if self.live is not None:
            self.live.update(mission_view(tracker, now, self.name), refresh=True)
        elif self.lines is not None:
            self._line = (tracker, now)
            if self._last is None or now - self._last >= self.every or \
                    len(tracker.failures) > self._failures:
                self._say()

    def _say(self) -> None:
        tracker, now = self._line
        self._last, self._failures = now, len(tracker.failures)
        print(progress_line(tracker, now, self.name), file=self.lines, flush=True)

    def close(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None
        elif self.lines is not None:
            if self._line is not None and self._line[1] != self._last:
                self._say()   # (the last state, once)
            self.lines = None
