"""exo_bringup.direct without ROS: a fake plant and controller ping-pong through the link; no
node is re-entered while it runs, the stack stays flat over a long lock-step chain, and what the
nodes publish still goes out in the same order."""

from __future__ import annotations

import sys

from exo_bringup.direct import DirectLink


class FakeStepper:
    def __init__(self, plant):
        self.plant = plant
        self.finished = False

    def start(self):
        self.plant.publish(0)

    def on_command(self, k):
        assert not self.plant.inside, "the plant was re-entered"
        self.plant.inside = True
        try:
            if k + 1 < self.plant.end:
                self.plant.publish(k + 1)
            else:
                self.finished = True
        finally:
            self.plant.inside = False


class FakePlant:
    def __init__(self, end):
        self.end, self.inside, self.direct, self.published = end, False, None, []
        self.depth_max = 0

    def publish(self, k):
        self.published.append(("state", k))
        self.depth_max = max(self.depth_max, len(_stack()))
        if self.direct is not None:
            self.direct.state(k)

    def take_command(self, k):
        self.stepper.on_command(k)


class FakeController:
    def __init__(self, plant):
        self.plant, self.inside, self.direct = plant, False, None

    def on_state(self, k):
        assert not self.inside, "the controller was re-entered"
        self.inside = True
        try:
            self.plant.published.append(("command", k))
            self.direct.command(k)
            self.plant.published.append(("controller_state", k))  # after its command, as the node does
        finally:
            self.inside = False


def _stack():
    f, out = sys._getframe(), []
    while f is not None:
        out.append(f)
        f = f.f_back
    return out


def test_long_chain_is_flat_and_in_order():
    plant = FakePlant(end=5000)
    ctrl = FakeController(plant)
    link = DirectLink(plant, ctrl)
    plant.stepper = link.guard(FakeStepper(plant))
    base = len(_stack())
    plant.stepper.start()
    assert plant.stepper.finished
    assert plant.depth_max - base < 20  # flat: no recursion over 5,000 periods
    expected = []
    for k in range(5000):
        expected += [("state", k), ("command", k), ("controller_state", k)]
    assert plant.published == expected
    assert link.states == link.commands == 5000


def test_a_controller_callback_outside_the_link_flushes_its_command():
    plant = FakePlant(end=3)
    ctrl = FakeController(plant)
    link = DirectLink(plant, ctrl)
    plant.stepper = link.guard(FakeStepper(plant))
    plant.publish(0)          # a state queued outside any stepper call (nothing delivered yet)
    assert plant.published == [("state", 0)]
    link.flush()              # what the controller's on_desired / retry does after answering
    assert plant.published[-1] == ("controller_state", 2) and plant.stepper.finished


def test_other_stepper_attributes_pass_through():
    plant = FakePlant(end=1)
    link = DirectLink(plant, FakeController(plant))
    g = link.guard(FakeStepper(plant))
    g.finished = True
    assert g.finished and g._stepper.finished


def test_a_catch_up_of_several_states_has_only_the_newest_answered():
    """Real time: a plant call that published several states (catching up) -> the controller
    answers the newest only (keep-last 1, as its subscription); lock-step never queues two."""
    plant = FakePlant(end=100)
    ctrl = FakeController(plant)
    link = DirectLink(plant, ctrl)

    class CatchUp(FakeStepper):
        def on_timer(self):
            for k in (10, 11, 12):
                self.plant.publish(k)

        def on_command(self, k):
            self.plant.published.append(("taken", k))

    plant.stepper = link.guard(CatchUp(plant))
    plant.stepper.on_timer()
    # the command is delivered once the controller's call has returned (after its controller state)
    assert plant.published == [("state", 10), ("state", 11), ("state", 12), ("command", 12),
                               ("controller_state", 12), ("taken", 12)]
    assert link.dropped == 2
