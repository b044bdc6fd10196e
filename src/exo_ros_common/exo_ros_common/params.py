"""Node parameters as data: one table per node, used by the node, the bringup and the launch file.

Each node lists its parameters once, as :class:`ParamSpec` entries (name, default, description,
a check). The node declares them from that table (:func:`exo_ros_common.node_main.declare_all`),
so the descriptions ``ros2 param describe`` shows and the checks that reject a bad
``ros2 param set`` are the table's; ``exo-bringup`` validates every parameter file and option
against the same tables *before* any node starts (one line naming the file, node, parameter and
what was expected); the launch file takes its arguments from them. ROS-free: importing this module
costs nothing (no rclpy, no numpy), so a bringup can validate before launching anything.

Run-time values arrive from rclpy as ``array.array`` for numeric arrays (``array('d', ...)``);
every check here takes them as the lists they are (:func:`as_list`). A refused value's reason
names what was wrong with it: the length, the element that is not finite or out of range (with
its joint), or the type, never a generic "expected a double array" for a value of the right type.

Types follow ROS 2 parameter rules: the type of the default is the parameter's type, and an
integer is not a double (``kp: [400, 300, ...]`` is an integer array; write ``400.0``), as
rclpy would refuse it at start-up.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

#: A check: value -> None if acceptable, else the reason ("expected X, got Y").
Check = Callable[[Any], "str | None"]

#: Parameters every rclpy node has (not in the tables).
STANDARD = {"use_sim_time": False}


def as_list(value: Any) -> Any:
    """``value`` as a list if it is an array of any kind rclpy hands over (``array.array``,
    tuple, list, a numpy array), else unchanged."""
    if isinstance(value, array.array):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    tolist = getattr(value, "tolist", None)
    if tolist is not None and getattr(value, "ndim", 0) == 1:
        return tolist()
    return value


def _ros_type(value: Any) -> str:
    """The ROS 2 parameter type name of a Python value."""
    value = as_list(value)
    if value is None:
        return "not set"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        kinds = {_ros_type(v) for v in value}
        if not kinds:
            return "empty array"
        if len(kinds) == 1:
            return f"{kinds.pop()} array"
        return "mixed array"
    return type(value).__name__


def _same_type(default: Any, value: Any) -> bool:
    want, got = _ros_type(default), _ros_type(value)
    if want == got:
        return True
    # an empty list fits any array type (ROS infers the type from the declaration)
    return got == "empty array" and want.endswith("array")


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter.

    Attributes
    ----------
    name : str
    default : bool, int, float, str or a list of one of them
        The value when nothing sets it; its type is the parameter's type. ``None`` with
        ``dynamic_typing`` for an optional parameter (unset by default).
    description : str
        What it is, with units (``ros2 param describe`` shows it).
    check : callable, optional
        ``check(value) -> None | reason``, run on start-up values and run-time changes.
    read_only : bool
        True: set at start-up only (most parameters); False: changeable at run time.
    dynamic_typing : bool
        Accept any type (the check decides), e.g. an optional list.
    """

    name: str
    default: Any
    description: str
    check: Check | None = None
    read_only: bool = True
    dynamic_typing: bool = False

    def validate(self, value: Any) -> str | None:
        """None if ``value`` is acceptable, else the reason."""
        value = as_list(value)
        if not self.dynamic_typing and not _same_type(self.default, value):
            hint = " (write the numbers with a decimal point, e.g. 5.0)" if (
                _ros_type(self.default).startswith("double") and _ros_type(value).startswith("integer")) else ""
            return f"expected a {_ros_type(self.default)}{hint}, got {_ros_type(value)} {value!r}"
        if self.check is not None:
            return self.check(value)
        return None


@dataclass(frozen=True)
class NodeParameters:
    """The parameter table of one node.

    Attributes
    ----------
    node : str
        The ROS node name (the key in parameter files).
    executable : str
        Console script / ``ros2 run`` executable name.
    package : str
    module : str
        Python module with ``main()`` (``python -m <module>``).
    params_file : str
        The node's parameter file in ``config/``.
    specs : tuple of ParamSpec
    """

    node: str
    executable: str
    package: str
    module: str
    params_file: str
    specs: tuple[ParamSpec, ...]

    def __getitem__(self, name: str) -> ParamSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs)

    def defaults(self) -> dict[str, Any]:
        return {s.name: s.default for s in self.specs if s.default is not None}

    def errors(self, values: Mapping[str, Any], where: str) -> list[str]:
        """One line per problem in ``values`` (a ``ros__parameters`` mapping): unknown names,
        wrong types, values the checks reject."""
        out = []
        for name, value in values.items():
            if name in STANDARD:
                if not _same_type(STANDARD[name], value):
                    out.append(f"{where}: {self.node}.{name}: expected a {_ros_type(STANDARD[name])}, "
                               f"got {_ros_type(value)} {value!r}")
                continue
            try:
                spec = self[name]
            except KeyError:
                out.append(f"{where}: {self.node}.{name}: expected one of the node's parameters "
                           f"{sorted(self.names)}, got an unknown name")
                continue
            reason = spec.validate(value)
            if reason:
                out.append(f"{where}: {self.node}.{name}: {reason}")
        return out


class ParameterFileError(ValueError):
    """A ROS 2 parameter file that cannot be read or does not have the expected layout."""


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """``{node: ros__parameters}`` of a ROS 2 parameter file (keys without a leading '/').

    Raises
    ------
    ParameterFileError
        Unreadable file, invalid YAML, or not the ``<node>: ros__parameters: {...}`` layout.
    """
    from exo_dynamics.errors import ConfigFileError
    from exo_dynamics.yamlio import parse_yaml  # the stack's one loader: repeated keys refused

    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterFileError(f"{path}: expected a readable UTF-8 parameter file, got {exc}") from None
    try:
        data = parse_yaml(text, str(path))
    except ConfigFileError as exc:
        raise ParameterFileError(str(exc)) from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ParameterFileError(f"{path}: expected a mapping '<node>: ros__parameters: ...', got "
                                 f"{type(data).__name__}")
    out = {}
    for key, entry in data.items():
        if not (isinstance(entry, Mapping) and isinstance(entry.get("ros__parameters"), Mapping)):
            raise ParameterFileError(f"{path}: {key}: expected 'ros__parameters:' with a mapping under it, "
                                     f"got {entry!r:.80}")
        out[str(key).lstrip("/")] = dict(entry["ros__parameters"])
    return out


# ---------------------------------------------------------------------------- common checks
def one_of(*values) -> Check:
    return lambda v: None if v in values else f"expected one of {list(values)}, got {v!r}"


def number(*, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           unit: str = "") -> Check:
    """A finite number within [lo, hi] (``lo_open``: > lo)."""
    def check(v):
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v <= hi
        if ok:
            return None
        rng = []
        if lo is not None:
            rng.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None:
            rng.append(f"<= {hi:g}")
        return f"expected a finite number {' and '.join(rng)}{' ' + unit if unit else ''}, got {v!r}"
    return check


def integer(*, lo: int | None = None, hi: int | None = None) -> Check:
    def check(v):
        if isinstance(v, int) and not isinstance(v, bool) and (lo is None or v >= lo) and (hi is None or v <= hi):
            return None
        rng = " and ".join(x for x in (f">= {lo}" if lo is not None else "", f"<= {hi}" if hi is not None else "") if x)
        return f"expected an integer {rng}, got {v!r}".replace("integer , ", "integer, ")
    return check


def vector(n: int, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None,
           unit: str = "", names: Sequence[str] | None = None) -> Check:
    """``n`` finite numbers, each within the bounds (``hi``: the plausible upper bound). The
    reason names what is wrong: the count, or the first element out of range and its index
    (and name, with ``names``)."""
    one = number(lo=lo, hi=hi, lo_open=lo_open)
    rng = [f"{'>' if lo_open else '>='} {lo:g}" if lo is not None else "", f"<= {hi:g}" if hi is not None else ""]
    bound = " and ".join(x for x in rng if x)
    expected = f"{n} finite numbers{' ' + bound if bound else ''}{' ' + unit if unit else ''}" + (
        f" (order {list(names)})" if names else "")

    def check(v):
        v = as_list(v)
        if not isinstance(v, list):
            return f"expected {expected}, got {type(v).__name__} {v!r}"
        if len(v) != n:
            return f"expected {expected}, got {len(v)} value(s) {v!r}"
        for i, x in enumerate(v):
            if one(x):
                what = "a non-finite value" if isinstance(x, float) and not math.isfinite(x) else (
                    "a value out of range" if isinstance(x, (int, float)) and not isinstance(x, bool) else
                    f"a {type(x).__name__}")
                at = f"{names[i]} (index {i})" if names and i < len(names) else f"index {i}"
                return f"expected {expected}, got {what} {x!r} at {at} of {v!r}"
        return None
    return check


def parse_topic_counts(entries, allow_empty: bool = False) -> list[tuple[str, int]] | str:
    """``/topic=count`` entries (``wait_for_topics``) as (topic, count) pairs, or the reason they
    are malformed. With ``allow_empty``, ``""`` entries are skipped (``[""]`` spells "none": ROS
    cannot type an empty list)."""
    entries = as_list(entries)
    if not isinstance(entries, list):
        return "expected a list of '/topic=count' strings"
    out = []
    for e in entries:
        if allow_empty and e == "":
            continue
        topic, _, count = str(e).partition("=")
        if not topic.startswith("/") or not (count or "1").isdigit():
            return f"expected entries '/topic=count', got {e!r}"
        out.append((topic, int(count or 1)))
    return out


def topic_counts(allow_empty: bool = False) -> Check:
    """A check for :func:`parse_topic_counts` entries."""
    def check(v):
        parsed = parse_topic_counts(v, allow_empty)
        return parsed if isinstance(parsed, str) else None
    return check


def wait_for_recorder_spec() -> ParamSpec:
    """The ``wait_for_recorder`` parameter, the same for every node that has it
    (:mod:`exo_ros_common.recorder_gate`)."""
    return ParamSpec("wait_for_recorder", False, "start only once the recorder has announced on /recorder/ready "
                     "that its readers matched every publisher (no first message lost to a reader that had not "
                     "matched yet); exo-bringup: true; false: a graph without a recorder")


def permutation_of(names: Sequence[str], what: str = "joints") -> Check:
    """The given names, each once, in any order."""
    names = list(names)

    def check(v):
        v = as_list(v)
        return None if sorted(v) == sorted(names) else \
            f"expected the {len(names)} {what} {names} in any order, got {list(v)}"
    return check
