"""URDF text for a RoverModel: the same description the controllers use, for the plant to load.

Loop-closing constraints (the rocker differential, four-bar loops) cannot be written in URDF;
the plant adds them after loading (see rover_sim.plant).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from rover_control.model.description import RoverModel, Shape

_JOINT_TYPE = {'passive': 'revolute', 'steering': 'revolute', 'wheel': 'continuous',
               'fixed': 'fixed'}
_COLOURS = {'wheel': '0.15 0.15 0.15 1', 'body': '0.85 0.55 0.15 1', 'link': '0.6 0.6 0.65 1'}


def _f(values) -> str:
    return ' '.join(f'{float(v):.9g}' for v in values)


def _geometry(shape: Shape) -> str:
    if shape.kind == 'box':
        return f'<box size="{_f(shape.size)}"/>'
    if shape.kind == 'sphere':
        return f'<sphere radius="{shape.radius:.9g}"/>'
    return f'<cylinder radius="{shape.radius:.9g}" length="{shape.length:.9g}"/>'


def _origin(shape: Shape) -> str:
    return f'<origin xyz="{_f(shape.xyz)}" rpy="{_f(shape.rpy)}"/>'


def rover_urdf(model: RoverModel) -> str:
    """The URDF (XML text) of ``model``: one <link> per link, one <joint> per joint."""
    out = ['<?xml version="1.0"?>', f'<robot name={quoteattr(model.name)}>']
    for name, link in model.links.items():
        inertial = link.inertial
        i = inertial.inertia
        colour = _COLOURS['wheel' if link.is_wheel else
                          'body' if name == model.root else 'link']
        out.append(f'  <link name={quoteattr(name)}>')
        out.append('    <inertial>')
        out.append(f'      <origin xyz="{_f(inertial.com)}" rpy="0 0 0"/>')
        out.append(f'      <mass value="{inertial.mass:.9g}"/>')
        out.append(f'      <inertia ixx="{i[0, 0]:.9g}" ixy="{i[0, 1]:.9g}" '
                   f'ixz="{i[0, 2]:.9g}" iyy="{i[1, 1]:.9g}" iyz="{i[1, 2]:.9g}" '
                   f'izz="{i[2, 2]:.9g}"/>')
        out.append('    </inertial>')
        for shape in link.shapes:
            out.append(f'    <visual>{_origin(shape)}<geometry>{_geometry(shape)}</geometry>'
                       f'<material name="c_{name}"><color rgba="{colour}"/></material>'
                       '</visual>')
        for shape in link.collision:
            out.append(f'    <collision>{_origin(shape)}<geometry>{_geometry(shape)}'
                       '</geometry></collision>')
        out.append('  </link>')
    for name, joint in model.joints.items():
        out.append(f'  <joint name={quoteattr(name)} type="{_JOINT_TYPE[joint.kind]}">')
        out.append(f'    <parent link={quoteattr(joint.parent)}/>')
        out.append(f'    <child link={quoteattr(joint.child)}/>')
        out.append(f'    <origin xyz="{_f(joint.xyz)}" rpy="{_f(joint.rpy)}"/>')
        if joint.kind != 'fixed':
            out.append(f'    <axis xyz="{_f(joint.axis)}"/>')
            lower = joint.lower if joint.lower is not None else 0.0
            upper = joint.upper if joint.upper is not None else 0.0
            out.append(f'    <limit lower="{lower:.9g}" upper="{upper:.9g}" '
                       f'effort="{joint.effort_limit:.9g}" '
                       f'velocity="{joint.velocity_limit:.9g}"/>')
            out.append(f'    <dynamics damping="{joint.damping:.9g}" friction="0"/>')
        out.append('  </joint>')
    out.append('</robot>')
    return '\n'.join(out) + '\n'
