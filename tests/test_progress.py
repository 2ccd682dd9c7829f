"""The episode progress line (oac_drake.progress): a Simulator monitor that shows the mode, the
accumulation frame, simulated and wall time and the time left on stderr, composes with the
terminal monitor, and prints the supervisor's messages above the line."""

from __future__ import annotations

import io
from types import SimpleNamespace

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from oac_drake.progress import EpisodeProgress, compose_monitors, format_seconds


class FakeOac:
    """mode(), accumulator_reports() and config as the OAC diagram has them: 'accumulate' with
    one frame accumulated per 0.5 s of simulated time out of 10 planned."""

    config = SimpleNamespace(explore=SimpleNamespace(frames=10),
                             birth=SimpleNamespace(frames=36))

    def mode(self, ctx):
        return "accumulate"

    def accumulator_reports(self, ctx):
        return (None,) * min(10, int(ctx.get_time() / 0.5))


def _sim():
    b = DiagramBuilder()          # a discrete system: one simulator step per 10 ms
    src = b.AddSystem(ConstantVectorSource([1.0]))
    hold = b.AddSystem(ZeroOrderHold(0.01, 1))
    b.Connect(src.get_output_port(), hold.get_input_port())
    return Simulator(b.Build())


def test_line_shows_mode_frames_times_and_eta_and_composes_with_a_stop():
    """The monitor wraps another one: the inner ReachedTermination stops the simulation at
    the same time; the line names the mode, the frame, sim and wall time, an ETA from the
    frames' pace (wall clock faked: 2 s per simulated second)."""
    clock = {"t": 0.0}
    sim = _sim()

    def fake_clock():
        clock["t"] = 2.0 * sim.get_context().get_time()
        return clock["t"]

    out = io.StringIO()
    p = EpisodeProgress("birth", file=out, min_interval=0.0, clock=fake_clock)

    def stop_at_3(ctx):
        return (EventStatus.ReachedTermination(None, "done") if ctx.get_time() >= 3.0
                else EventStatus.Succeeded())

    sim.set_monitor(p.monitor(FakeOac(), 100.0, stop_at_3))
    sim.AdvanceTo(100.0)
    p.close()
    assert sim.get_context().get_time() == pytest.approx(3.0, abs=0.02)
    line = p.last_line
    assert line.startswith("birth [accumulate] | frame 6/10 | sim 3.0 s | wall 6 s | x0.50"), line
    # 4 frames to go at 1 s wall each
    assert line.endswith("ETA 4 s"), line
    assert "birth [accumulate]" in out.getvalue() and p.updates > 10


def test_messages_above_the_line_and_disable():
    out = io.StringIO()
    p = EpisodeProgress("run", file=out)
    p("attempt 0: EGA4 -> success")
    assert "attempt 0: EGA4 -> success" in out.getvalue()
    quiet = io.StringIO()
    q = EpisodeProgress("run", file=quiet, disable=True)
    q("nothing")
    sim = _sim()
    sim.set_monitor(q.monitor(FakeOac(), 1.0))
    sim.AdvanceTo(1.0)
    q.close()
    assert quiet.getvalue() == ""


def test_eta_is_an_upper_bound_from_t_max_outside_accumulation():
    class Observing(FakeOac):
        def mode(self, ctx):
            return "observe"

    sim = _sim()
    p = EpisodeProgress("birth", file=io.StringIO(), min_interval=0.0,
                        clock=lambda: 4.0 * sim.get_context().get_time())
    sim.set_monitor(p.monitor(Observing(), 10.0))
    sim.AdvanceTo(2.0)
    assert p.last_line.endswith("ETA <= 32 s (t_max 10 s)"), p.last_line


def test_compose_monitors_returns_the_first_stop():
    calls = []

    def a(ctx):
        calls.append("a")
        return EventStatus.Succeeded()

    def b(ctx):
        calls.append("b")
        return EventStatus.ReachedTermination(None, "b")

    def c(ctx):
        calls.append("c")
        return EventStatus.Succeeded()

    st = compose_monitors(a, None, b, c)(None)
    assert calls == ["a", "b"] and st.severity() == EventStatus.Severity.kReachedTermination


def test_format_seconds():
    assert [format_seconds(v) for v in (None, 5.4, 65, 3725)] == ["?", "5 s", "1 min 05 s",
                                                                  "1 h 02 min"]
