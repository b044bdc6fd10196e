"""The plant node's own pacing (PlantSimulator.spin, no rclpy timer): ticks on the phase they
started on, events served in between without a tick, a late tick followed by the next one due
after it (no burst, as an rclpy timer skips what it missed), no tick while not pacing. Driven
with a fake clock and a fake executor (no ROS graph)."""

from types import SimpleNamespace

import pytest

from exo_sim import plant_node
from exo_sim.plant_node import PlantSimulator

P = 0.001


class Clock:
    def __init__(self, t: float):
        self.t = t

    def __call__(self) -> float:
        return self.t


class Executor:
    """spin_once: the next scripted event's delay if it comes within the timeout (the clock moves
    to it), else the whole timeout."""

    def __init__(self, clock: Clock, events=()):
        self.clock, self.events, self.timeouts = clock, list(events), []

    def spin_once(self, timeout_sec: float) -> None:
        self.timeouts.append(timeout_sec)
        if self.events and self.events[0] <= timeout_sec:
            self.clock.t += self.events.pop(0)
        else:
            self.clock.t += timeout_sec


def node(clock: Clock, first: float | None):
    ticks = []
    n = SimpleNamespace(pace_at=first, pace_period=P)
    n.on_pace = lambda: ticks.append(clock.t)
    return n, ticks


@pytest.fixture
def clock(monkeypatch):
    c = Clock(100.0)
    monkeypatch.setattr(plant_node.time, "monotonic", c)
    return c


def test_ticks_keep_their_phase_and_events_come_between(clock):
    n, ticks = node(clock, 100.0003)
    ex = Executor(clock, events=[0.0001, 0.0005])  # two events before the first tick, then none
    for _ in range(40):
        PlantSimulator.spin(n, ex)
    assert len(ticks) == 38  # 40 iterations, two of which served an event
    assert ticks == pytest.approx([100.0003 + k * P for k in range(38)], abs=1e-12)
    assert n.pace_at == pytest.approx(100.0003 + 38 * P, abs=1e-12)


def test_a_late_tick_is_followed_by_the_next_one_due_after_it(clock):
    n, ticks = node(clock, 100.001)
    ex = Executor(clock)
    PlantSimulator.spin(n, ex)
    assert ticks == pytest.approx([100.001])
    clock.t += 0.0035  # the process stalled: 3.5 periods late
    PlantSimulator.spin(n, ex)  # the overdue tick at once, no wait
    assert ex.timeouts == pytest.approx([0.001])
    assert ticks[-1] == pytest.approx(100.0045)
    assert n.pace_at == pytest.approx(100.005, abs=1e-12)  # the next boundary after now, no burst
    PlantSimulator.spin(n, ex)
    assert ticks[-1] == pytest.approx(100.005)


def test_no_tick_while_not_pacing(clock):
    n, ticks = node(clock, None)
    ex = Executor(clock)
    for _ in range(3):
        PlantSimulator.spin(n, ex)
    assert ticks == [] and ex.timeouts == [0.1, 0.1, 0.1]


def test_pacing_stopped_by_an_event_gives_no_tick(clock):
    n, ticks = node(clock, 100.001)

    class Stopping(Executor):
        def spin_once(self, timeout_sec):
            super().spin_once(timeout_sec)
            n.pace_at = None  # an event's callback ended the pacing (the run finished)

    PlantSimulator.spin(n, Stopping(clock))
    assert ticks == [] and n.pace_at is None
