"""URDF export of the 9-DOF model, for RViz / Foxglove and for cross-checking with Pinocchio.

Tree: ``world`` -(fixed, rotation)-> ``sagittal`` -(prismatic x, ``pelvis_x``)-> ``pelvis_x_link``
-(prismatic y, ``pelvis_y``)-> ``pelvis`` -> revolute ``trunk``, ``l_hip`` -> ``l_knee`` ->
``l_ankle``, ``r_hip`` -> ``r_knee`` -> ``r_ankle``. Joint names are the model's coordinate names,
so a ``sensor_msgs/JointState`` of the stack drives the URDF directly.

Each revolute joint sits at the origin of its modified-DH frame: ``origin xyz = (a_{i-1}, 0, 0)``
in the parent segment's frame, axis z, zero angle = the DH zero. Each segment is a uniform rod
along its x axis: mass m, centre of mass at (l/2, 0, 0), inertia diag(0, m l^2/12, m l^2/12).

The model lives in a vertical plane with y up; ROS frames have z up. The fixed ``world ->
sagittal`` joint rotates by +90 deg about x, so the model's plane is the world x-z plane (x
forward, z up, the model's out-of-plane z axis = world -y, a view from the subject's right).
Gravity along world -z is then exactly the model's -y, and Pinocchio's default gravity applies.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Protocol, Sequence
from xml.sax.saxutils import escape


class _Named(Protocol):
    name: str


class UrdfSource(Protocol):
    """What the export reads of a model (an :class:`~exo_dynamics.model.ExoModel` is one).

    A protocol rather than an import of :mod:`.model`, which imports this module.
    """

    @property
    def subject(self) -> _Named: ...

    @property
    def masses(self) -> Sequence[float]: ...

    @property
    def lengths(self) -> Sequence[float]: ...

_LINK_OF_JOINT = {
    "trunk": "trunk", "l_hip": "l_thigh", "l_knee": "l_shank", "l_ankle": "l_foot",
    "r_hip": "r_thigh", "r_knee": "r_shank", "r_ankle": "r_foot",
}
# (joint, parent link, index of the DH length a_{i-1} in the segment vector, or None)
_REVOLUTE = (
    ("trunk", "pelvis", None),
    ("l_hip", "pelvis", None), ("l_knee", "l_thigh", 1), ("l_ankle", "l_shank", 2),
    ("r_hip", "pelvis", None), ("r_knee", "r_thigh", 4), ("r_ankle", "r_shank", 5),
)
_COLOUR = {"trunk": "0.6 0.6 0.6 1", "l": "0.85 0.45 0.1 1", "r": "0.2 0.6 0.3 1"}


def _f(x: float) -> str:
    return repr(float(x))


def model_to_urdf(model: UrdfSource, name: str | None = None) -> str:
    """URDF text of ``model`` (see the module docstring for the tree and conventions)."""
    robot = escape(name or f"exo_{model.subject.name}")
    masses, lengths = model.masses, model.lengths
    out = ['<?xml version="1.0"?>',
           f'<!-- 9-DOF sagittal human + exoskeleton model of subject {escape(model.subject.name)}, '
           f'exported by exo_dynamics. Uniform rods; masses are human + exoskeleton. -->',
           f'<robot name="{robot}">',
           '  <link name="world"/>', '  <link name="sagittal"/>', '  <link name="pelvis_x_link"/>',
           '  <link name="pelvis"/>',
           '  <joint name="world_to_sagittal" type="fixed">',
           '    <parent link="world"/><child link="sagittal"/>',
           f'    <origin xyz="0 0 0" rpy="{_f(math.pi / 2)} 0 0"/>',
           '  </joint>']
    for joint, parent, child, axis in (("pelvis_x", "sagittal", "pelvis_x_link", "1 0 0"),
                                       ("pelvis_y", "pelvis_x_link", "pelvis", "0 1 0")):
        out += [f'  <joint name="{joint}" type="prismatic">',
                f'    <parent link="{parent}"/><child link="{child}"/>',
                '    <origin xyz="0 0 0" rpy="0 0 0"/>', f'    <axis xyz="{axis}"/>',
                '    <limit lower="-100" upper="100" effort="1e6" velocity="100"/>',
                '  </joint>']
    for i, (joint, parent, a_index) in enumerate(_REVOLUTE):
        link = _LINK_OF_JOINT[joint]
        m, l = masses[i], lengths[i]
        a = 0.0 if a_index is None else lengths[a_index]
        izz = m * l * l / 12
        colour = _COLOUR["trunk" if link == "trunk" else link[0]]
        out += [f'  <link name="{link}">',
                '    <inertial>',
                f'      <origin xyz="{_f(l / 2)} 0 0" rpy="0 0 0"/>',
                f'      <mass value="{_f(m)}"/>',
                f'      <inertia ixx="0" ixy="0" ixz="0" iyy="{_f(izz)}" iyz="0" izz="{_f(izz)}"/>',
                '    </inertial>',
                '    <visual>',
                f'      <origin xyz="{_f(l / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>',
                f'      <geometry><cylinder radius="0.03" length="{_f(l)}"/></geometry>',
                f'      <material name="{link}_colour"><color rgba="{colour}"/></material>',
                '    </visual>',
                '  </link>',
                f'  <joint name="{joint}" type="revolute">',
                f'    <parent link="{parent}"/><child link="{link}"/>',
                f'    <origin xyz="{_f(a)} 0 0" rpy="0 0 0"/>',
                '    <axis xyz="0 0 1"/>',
                f'    <limit lower="{_f(-2 * math.pi)}" upper="{_f(2 * math.pi)}" effort="1e4" '
                'velocity="100"/>',
                '  </joint>']
    out.append('</robot>')
    return "\n".join(out) + "\n"


def save_urdf(model: UrdfSource, path: str | Path, name: str | None = None) -> Path:
    """Write :func:`model_to_urdf` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(model_to_urdf(model, name))
    return path
