"""A law's state on the wire (issue #22 item 4; ROS-free: the controller node converts).

The adaptive law's estimate theta_hat travels on ``/<controller_name>/law_state`` as a
``sensor_msgs/JointState`` whose ``name`` are the parameter names and ``position`` their values
(SI: D and J in kg m^2, E in kg m), so Foxglove, PlotJuggler or a rosbags user plots
``position[i]`` by name without a custom message type:

==================  ====================================================================
field               meaning
==================  ====================================================================
``header.stamp``    the stamp of the measured state answered
``header.frame_id`` the law's name (``adaptive``)
``name`` (24)       ``l_D11 .. l_J_ankle, r_D11 .. r_J_ankle``
                    (:data:`exo_dynamics.regressor.LEG_THETA_NAMES`, left leg first)
``position`` (24)   theta_hat in force at that state: the estimate the torque answering it used
``velocity``,       empty
``effort``
==================  ====================================================================

When: with the controller state (every ``state_every_n``-th answered state) and at the first
state a law answers after it starts (node start, law switch or new gains), so the estimate's
starting value (the rule: theta_hat = the controller's model, :meth:`~exo_control.laws.adaptive.
AdaptiveComputedTorque.initial_state`, at every start of the law) is always in the bag. Laws
without a state (PD, PD+G, CT, sliding mode) publish nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

from exo_dynamics.regressor import LEG_THETA_NAMES

#: The parameter names of the adaptive law's state, in its order (left leg, then right).
ADAPTIVE_STATE_NAMES: tuple[str, ...] = tuple(f"{side}_{n}" for side in ("l", "r") for n in LEG_THETA_NAMES)

#: Names of each stateful law's state published on the law-state topic, by law name.
STATE_NAMES: dict[str, tuple[str, ...]] = {"adaptive": ADAPTIVE_STATE_NAMES}


def state_names(law_name: str) -> tuple[str, ...]:
    """The published names of law ``law_name``'s state; () if it publishes none."""
    return STATE_NAMES.get(law_name, ())


@dataclass
class LawStateSampler:
    """Which answered states carry a law-state message (module docstring).

    Parameters
    ----------
    every_n : int
        The controller state's decimation (``state_every_n``, >= 1).
    """

    every_n: int
    _fresh: bool = True

    def restart(self) -> None:
        """The law (re)started: its next answered state is published."""
        self._fresh = True

    def due(self, answered: int) -> bool:
        """Whether the state answered as number ``answered`` (1 = the first) is published."""
        due = self._fresh or (answered - 1) % self.every_n == 0
        self._fresh = False
        return due

