"""Parameter tables from the code: ``python -m rover_control.tools.docs params`` prints the
parameter table of every node from its declared ``Param`` specs; ``params --write`` puts them into
docs/parameters.md, and the table of the most often changed ones into the README, so the
documentation cannot drift from the code (test/test_readme.py checks both)."""

from __future__ import annotations

import importlib
import sys

# node name -> module holding its PARAMS list
NODE_MODULES = {
    'plant': 'rover_sim.plant_node',
    'kinematics': 'rover_control.nodes.kinematics_node',
    'contact_angle_estimator': 'rover_control.nodes.contact_angle_node',
    'traction_controller': 'rover_control.nodes.traction_node',
    'torque_optimizer': 'rover_control.nodes.torque_optimizer_node',
    'path_planner': 'rover_control.nodes.path_planner_node',
    'path_follower': 'rover_control.nodes.path_follower_node',
}


def node_params() -> dict:
    """{node name: [Param, ...]} for every node whose module exists."""
    out = {}
    for node, module in NODE_MODULES.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                continue
            raise
        out[node] = list(getattr(mod, 'PARAMS'))
    return out


# the README's short table: the parameters users change most, per node
README_PARAMS = {
    'traction_controller': ('mode', 'ground', 'use_feedforward', 'torque_limit', 'slip_setpoint',
                            'speed_kp', 'speed_ki', 'q_slip', 'q_integral', 'r_torque'),
    'plant': ('ground', 'friction', 'real_time_factor', 'terrain', 'terrain_course',
              'control_rate',
              'lockstep', 'command_timing'),
    'torque_optimizer': ('ground', 'friction', 'objective'),
    'kinematics': ('max_linear_speed', 'max_angular_speed', 'use_contact_angles'),
    'contact_angle_estimator': ('estimator',),
}


def _default(p) -> str:
    default = repr(p.default) if isinstance(p.default, str) else p.default
    return f'`{default}`' + (f' {p.unit}' if p.unit else '')


def readme_table() -> str:
    """Markdown: the README's table of ``README_PARAMS`` (node, name, default with unit, live,
    description)."""
    declared = node_params()
    lines = ['| node | parameter | default | live | what it does |', '|---|---|---|---|---|']
    for node, names in README_PARAMS.items():
        by_name = {p.name: p for p in declared[node]}
        for k, name in enumerate(names):
            p = by_name[name]
            listed = all(str(c) in p.description for c in p.choices)
            choices = f' ({" / ".join(map(str, p.choices))})' if p.choices and not listed else ''
            lines.append(f'| {f"`{node}`" if k == 0 else ""} | `{name}` | {_default(p)} | '
                         f'{"no" if p.read_only else "yes"} | {p.description}{choices} |')
    return '\n'.join(lines) + '\n'


def _range(p) -> str:
    if p.choices:
        return ' \\| '.join(map(str, p.choices))
    if p.lo is None and p.hi is None:
        return ''
    if isinstance(p.default, int) and not isinstance(p.default, bool):
        return f'[{int(p.lo)}, {int(p.hi)}]'
    return f'[{p.lo:g}, {p.hi:g}]'


def params_table() -> str:
    """Markdown: one table per node (name, default, unit, range, live, description)."""
    lines = []
    for node, params in node_params().items():
        lines.append(f'#### `{node}`')
        lines.append('')
        lines.append('| parameter | default | unit | range | live | description |')
        lines.append('|---|---|---|---|---|---|')
        for p in params:
            default = repr(p.default) if isinstance(p.default, str) else p.default
            lines.append(f'| `{p.name}` | `{default}` | {p.unit} | {_range(p)} | '
                         f'{"no" if p.read_only else "yes"} | {p.description} |')
        lines.append('')
    return '\n'.join(lines)


START, END = '<!-- parameters: start -->', '<!-- parameters: end -->'
PARAMETERS_DOC = 'docs/parameters.md'
README_DOC = 'README.md'


def _replace_between(path, table: str) -> bool:
    """Replace what stands between the markers in ``path`` with ``table``; True if changed."""
    from pathlib import Path
    path = Path(path)
    text = path.read_text()
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f'{head}{START}\n{table}{END}{tail}'
    if new != text:
        path.write_text(new)
        return True
    return False


def write_tables(path=PARAMETERS_DOC, readme=README_DOC) -> bool:
    """Write the generated tables into ``path`` (every parameter) and ``readme`` (the short
    table); True if either changed."""
    changed = _replace_between(path, params_table())
    return _replace_between(readme, readme_table()) or changed


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] != ['params']:
        print(f'usage: python -m rover_control.tools.docs params [--write [{PARAMETERS_DOC}]]',
              file=sys.stderr)
        return 2
    if argv[1:2] == ['--write']:
        path = argv[2] if len(argv) > 2 else PARAMETERS_DOC
        changed = write_tables(path)
        print(f'{path} and {README_DOC}: parameter tables ' +
              ('updated' if changed else 'already current'))
        return 0
    print(params_table())
    return 0


if __name__ == '__main__':
    sys.exit(main())
