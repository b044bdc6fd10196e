"""The composed plant and controller linked directly: the control step and the plant step in
one callback (issue #20 item 3).

With the plant and the controller in one process (:mod:`exo_bringup.composed`), a state would
otherwise go plant -> DDS -> the executor -> controller and its command back the same way: two
intra-process DDS deliveries and two executor wake-ups inside every control period. The link
hands the state's bytes from the plant's publishing callback straight to the controller's
``on_state`` and the command's bytes straight back to the plant's ``take_command``, in the same
callback. Both are still published as before (the recorder, a live viewer, anyone else sees the
same topics and the bag holds the same messages). The two nodes' subscriptions to each other's
topics (the controller's states, the plant's commands) stay in the graph and matched, so every
count and tool sees the same graph, but they are detached from the executor
(:func:`exo_ros_common.node_main.detach_from_executor`): the DDS copies the nodes would receive
from each other are never taken, so they wake no executor and run no Python (before, each was
taken and dropped unread: two executor wake-ups per control period).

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

from exo_ros_common.node_main import detach_from_executor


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
        # each other's DDS copies: still matched (the graph and every count unchanged), never taken
        for node, sub in ((plant, getattr(plant, "cmd_sub", None)), (controller, getattr(controller, "state_sub", None))):
            if sub is not None:
                detach_from_executor(node, sub)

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
    (every other attribute is the stepper's).

    The guarded calls are built once, as attributes of the guard (found without ``__getattr__``):
    the plant calls into its stepper a few times per control period."""

    def __init__(self, stepper, link: DirectLink):
        object.__setattr__(self, "_stepper", stepper)
        object.__setattr__(self, "_link", link)
        depth = [0]  # calls into the stepper under way (a delivery flushes at the outermost's end)
        for name in _STEPPER_CALLS:
            method = getattr(stepper, name, None)
            if method is not None:
                object.__setattr__(self, name, self._guarded(method, depth, link))

    @staticmethod
    def _guarded(method, depth: list, link: DirectLink):
        def call(*args, **kwargs):
            depth[0] += 1
            try:
                return method(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    link.flush()

        return call

    def __getattr__(self, name):
        return getattr(self._stepper, name)

    def __setattr__(self, name, value):
        setattr(self._stepper, name, value)


def link(nodes: tuple) -> DirectLink | None:
    """Link the composed plant (``nodes[0]``) and controller (``nodes[1]``) unless the plant's
    ``rt_direct`` parameter is false (then they talk through DDS, as separate processes do)."""
    plant, controller = nodes[0], nodes[1]
    if not plant.rt_direct:
        return None
    return DirectLink(plant, controller)
