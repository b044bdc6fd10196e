"""The composed plant and controller linked directly: the control step and the plant step in
one callback (issue #20 item 3).

With the plant and the controller in one process (:mod:`exo_bringup.composed`), a state would
otherwise go plant -> DDS -> the executor -> controller and its command back the same way: two
intra-process DDS deliveries and two executor wake-ups inside every control period. The link
hands the state's bytes from the plant's publishing callback straight to the controller's
``on_state`` and the command's bytes straight back to the plant's ``take_command``, in the same
callback. Both are still published as before (the recorder, a live viewer, anyone else sees the
same topics and the bag holds the same messages); the DDS copies the two nodes would receive from
each other are dropped unread (their subscriptions stay, so the graph looks the same).

Neither node is re-entered: what a node publishes while it runs is queued, and delivered once
its call has returned (the plant's: every call into its stepper, :class:`StepperGuard`; the
controller's: its callbacks that answer states, :meth:`DirectLink.flush`). A lock-step run would
otherwise recurse (state -> command -> next state -> ...) for its whole length: the link delivers
in a loop instead (a trampoline), so the stack stays flat; the chain ends where a node waits (the
controller for desired samples, the plant for the recorder), and the executor takes over as
before. What each node computes is unchanged: the lock-step bags equal the unlinked ones message
for message (``test/test_graph_compose.py``). In real time a state is answered right after the
plant's timer call that published it, before the next period is due; a call that published
several states (the plant catching up after a stall) has only the newest answered, as the
controller's keep-last-1 subscription would (answering each stale state made a late plant later
still: measured, docs/realtime.md). In lock-step one state is out at a time, so none is dropped.
"""

from __future__ import annotations

from collections import deque


class DirectLink:
    """States from the plant to the controller and commands back, by direct call.

    Parameters
    ----------
    plant : exo_sim.plant_node.PlantSimulator
    controller : exo_control.controller_node.Controller
    """

    def __init__(self, plant, controller):
        self.plant = plant
        self.controller = controller
        self._states: deque[bytes] = deque()
        self._commands: deque[bytes] = deque()
        self._busy = False
        self.states = 0
        self.commands = 0
        self.dropped = 0  # states superseded before the controller took them (real-time catch-up)
        plant.direct = self
        controller.direct = self

    def state(self, data: bytes) -> None:
        """The plant published a state (serialized JointState): the controller answers it once the
        plant's call has returned."""
        self.states += 1
        self._states.append(data)

    def command(self, data: bytes) -> None:
        """The controller published a command: the plant takes it once the controller's call has
        returned."""
        self.commands += 1
        self._commands.append(data)

    def flush(self) -> None:
        """Deliver what is queued, in a loop (a no-op inside a delivery: the loop takes it)."""
        if self._busy:
            return
        self._busy = True
        try:
            while self._states or self._commands:
                if self._commands:  # the answer first: the plant steps on it, then its next state
                    self.plant.take_command(self._commands.popleft())
                else:
                    while len(self._states) > 1:  # the newest only (keep-last 1, as the subscription)
                        self._states.popleft()
                        self.dropped += 1
                    self.controller.on_state(self._states.popleft())
        finally:
            self._busy = False

    def guard(self, stepper) -> "StepperGuard":
        """The plant's stepper, delivering after each call into it."""
        return StepperGuard(stepper, self)


#: The stepper's methods that may publish a state (through the plant's sink). Not
#: ``set_max_command_age``: the plant calls it from a worker thread too (the law's age computed),
#: and a delivery must stay on the executor's thread.
_STEPPER_CALLS = frozenset(("start", "on_command", "on_timer", "on_watchdog", "on_progress", "on_controller",
                            "abort"))


class StepperGuard:
    """A :class:`exo_sim.stepping.Stepper` whose calls, once the outermost returns, flush the link
    (every other attribute is the stepper's)."""

    def __init__(self, stepper, link: DirectLink):
        object.__setattr__(self, "_stepper", stepper)
        object.__setattr__(self, "_link", link)
        object.__setattr__(self, "_depth", 0)

    def __getattr__(self, name):
        value = getattr(self._stepper, name)
        if name not in _STEPPER_CALLS:
            return value

        def call(*args, **kwargs):
            object.__setattr__(self, "_depth", self._depth + 1)
            try:
                return value(*args, **kwargs)
            finally:
                object.__setattr__(self, "_depth", self._depth - 1)
                if self._depth == 0:
                    self._link.flush()

        return call

    def __setattr__(self, name, value):
        setattr(self._stepper, name, value)


def link(nodes: tuple) -> DirectLink | None:
    """Link the composed plant (``nodes[0]``) and controller (``nodes[1]``) unless the plant's
    ``rt_direct`` parameter is false (then they talk through DDS, as separate processes do)."""
    plant, controller = nodes[0], nodes[1]
    if not plant.rt_direct:
        return None
    return DirectLink(plant, controller)
