"""exo_control: the paper's control laws (PD, PD + G, computed torque) and the controller node.

The laws (:mod:`exo_control.laws`), gains (:mod:`exo_control.gains`) and the desired trajectory
from samples (:mod:`exo_control.desired`) are plain Python + numpy; only
:mod:`exo_control.controller_node` imports rclpy. The names below load on first use, so that
importing the package (as the node's entry point does, before its stop handlers are in) costs
nothing.
"""

_EXPORTS = {
    "Gains": "gains", "ComputedTorque": "laws", "ControlLaw": "laws", "DISPLAY_NAMES": "laws",
    "LAW_NAMES": "laws", "PD": "laws", "PDGravity": "laws", "make_law": "laws",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
