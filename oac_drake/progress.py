"""Progress of a simulated episode: one tqdm line on standard error while ``AdvanceTo`` runs.

An OAC episode is one ``Simulator.AdvanceTo`` (:func:`oac_drake.oac.episode.simulate_episode`):
for the tens of seconds it takes nothing returns to the caller. :class:`EpisodeProgress` shows
what is happening meanwhile, through a simulator *monitor* (Drake calls it after every step),
so the time still advances only inside the ``Simulator``::

    birth [accumulate] | frame 12/36 | sim 21.4 s | wall 31 s | x0.69 | ETA 38 s

the sequencer's mode, the accumulation frame, the simulated and the wall time, the real-time
factor and the estimated time left: during accumulation from the frames still to capture
(their wall time so far), else an upper bound from ``t_max`` (``ETA <= ...``: an episode ends
at its first terminal mode, usually long before ``t_max``). The supervisor's decisions
(``progress`` messages) are printed above the line with :func:`tqdm.tqdm.write`, so there is one
progress mechanism and it never garbles the line.

The monitor composes: :meth:`EpisodeProgress.monitor` wraps another monitor (e.g.
:func:`oac_drake.oac.episode.terminal_monitor`) and returns its status, so stopping at a terminal
mode is unchanged::

    from oac_drake.oac.episode import terminal_monitor
    from oac_drake.progress import EpisodeProgress

    p = EpisodeProgress("my episode")
    sim.set_monitor(p.monitor(oac, t_max, terminal_monitor(oac)))
    sim.AdvanceTo(t_max)
    p.close()

``simulate_episode(..., progress=p)`` and ``run_episode(..., progress=p)`` do exactly this. All
output goes to ``file`` (default: standard error, so standard output keeps the command's data;
docs/cli.md); ``disable=True`` (``--quiet``) prints nothing.
"""

from __future__ import annotations

import sys
import time
from typing import Callable

__all__ = ["EpisodeProgress", "compose_monitors", "format_seconds"]


def format_seconds(s: float | None) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min`` (``?`` for None)."""
    if s is None or s != s or s < 0:
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


def compose_monitors(*monitors: Callable) -> Callable:
    """One simulator monitor calling ``monitors`` in order (None entries are skipped): the first
    status that is not "succeeded" (e.g. a ``ReachedTermination``) is returned, else the last."""
    from pydrake.systems.framework import EventStatus

    mons = [m for m in monitors if m is not None]

    def monitor(root_context):
        status = EventStatus.Succeeded()
        for m in mons:
            status = m(root_context)
            if status.severity() != EventStatus.Severity.kSucceeded:
                return status
        return status

    return monitor


class EpisodeProgress:
    """A progress line for simulated episodes and the supervisor's messages above it.

    An instance is a ``callable(str)`` (what the OAC supervisor's ``progress`` argument takes:
    each decision is printed above the line) with :meth:`monitor` to show the line during one
    ``AdvanceTo``; one instance serves several episodes in turn (each :meth:`monitor` starts a
    new line, :meth:`close` ends it).

    Args:
        label: first word of the line (e.g. the command: ``birth``, ``run``).
        file: where to write (default ``sys.stderr`` at the time of writing).
        disable: print nothing at all (neither line nor messages).
        min_interval: wall seconds between two refreshes of the line (default 0.5 on a
            terminal, 5 when writing to a file or pipe, e.g. a CI log).
        clock: wall clock (seconds); tests give a fake one.
    """

    def __init__(self, label: str = "episode", *, file=None, disable: bool = False,
                 min_interval: float | None = None, clock: Callable[[], float] = time.perf_counter):
        self.label = str(label)
        self._file = file
        self.disable = bool(disable)
        self._min_interval = min_interval
        self._clock = clock
        self._bar = None
        self.last_line: str | None = None     # the last text shown (for tests and logs)
        self.updates = 0

    @property
    def file(self):
        return self._file if self._file is not None else sys.stderr

    @property
    def min_interval(self) -> float:
        if self._min_interval is not None:
            return float(self._min_interval)
        try:
            tty = bool(self.file.isatty())
        except (AttributeError, ValueError):
            tty = False
        return 0.5 if tty else 5.0

    # -- messages -------------------------------------------------------------------------
    def __call__(self, message: str) -> None:
        """Print ``message`` above the progress line."""
        self.write(message)

    def write(self, message: str) -> None:
        if self.disable:
            return
        from tqdm import tqdm

        tqdm.write(str(message), file=self.file)
        self.file.flush()

    # -- the line ---------------------------------------------------------------------------
    def monitor(self, oac, t_max: float, inner: Callable | None = None) -> Callable:
        """A simulator monitor showing the line for one episode of ``oac`` (an
        :class:`~oac_drake.oac.diagram.OacDiagram`, or anything with ``mode(root_context)``)
        simulated up to ``t_max``; it calls ``inner`` (another monitor) first and returns its
        status (or "succeeded")."""
        from pydrake.systems.framework import EventStatus

        self.close()
        t_max = float(t_max)
        wall0 = self._clock()
        state = {"next": wall0, "frame0": None}
        if not self.disable:
            from tqdm import tqdm

            self._bar = tqdm(total=None, file=self.file, bar_format="{desc}", leave=True,
                             dynamic_ncols=True, mininterval=0.0)
            self._show(self._line("start", 0.0, 0.0, t_max, None, state))

        def monitor(root_context):
            status = inner(root_context) if inner is not None else EventStatus.Succeeded()
            if self._bar is None:
                return status
            now = self._clock()
            if now >= state["next"]:
                state["next"] = now + self.min_interval
                t = float(root_context.get_time())
                mode = _mode(oac, root_context)
                frames = _frames(oac, root_context)
                self._show(self._line(mode, t, now - wall0, t_max, frames, state, now))
            return status

        return monitor

    def close(self) -> None:
        """End the current line (it stays on screen with its last text)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def _show(self, text: str) -> None:
        self.last_line = text
        self.updates += 1
        if self._bar is not None:
            self._bar.set_description_str(text, refresh=True)

    def _line(self, mode, t, wall, t_max, frames, state, now=None) -> str:
        parts = [f"{self.label} [{mode}]"]
        eta = None
        bound = False
        if frames is not None and frames[1] > 0:
            done, total = frames
            parts.append(f"frame {done}/{total}")
            if done >= 1:
                if state["frame0"] is None:
                    state["frame0"] = (done, now if now is not None else self._clock())
                d0, w0 = state["frame0"]
                if done > d0 and now is not None:
                    eta = (total - done) * (now - w0) / (done - d0)
        parts.append(f"sim {t:.1f} s")
        parts.append(f"wall {format_seconds(wall)}")
        rate = t / wall if wall > 0 else None
        if rate:
            parts.append(f"x{rate:.2f}")
        if eta is None and rate:
            eta, bound = max(t_max - t, 0.0) / rate, True
        parts.append(("ETA <= " if bound else "ETA ") + format_seconds(eta)
                     + (f" (t_max {t_max:.0f} s)" if bound else ""))
        return " | ".join(parts)


def _mode(oac, root_context) -> str:
    try:
        return str(oac.mode(root_context))
    except Exception:  # noqa: BLE001 - the line must never break a simulation
        return "?"


#: modes of the OAC diagram's ``mode`` output while an object is turned and accumulated
ACCUMULATING = ("accumulate", "rotate", "capture")


def _frames(oac, root_context):
    """(accumulation frames captured, frames planned) while the diagram accumulates, else None:
    the accumulator's reports of the running session against the configured frames."""
    try:
        if str(oac.mode(root_context)) not in ACCUMULATING:
            return None
        done = len(oac.accumulator_reports(root_context))
        cfg = oac.config
        total = getattr(getattr(cfg, "explore", None), "frames", None) or cfg.birth.frames
        return int(done), int(total)
    except Exception:  # noqa: BLE001 - the line must never break a simulation
        return None
