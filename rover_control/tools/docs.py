"""Parameter tables from the code: ``python -m rover_control.tools.docs params`` prints the
parameter table of every node from its declared ``Param`` specs; ``params --write`` puts them into
docs/parameters.md, so the documentation cannot drift from the code (test/test_readme.py
checks it)."""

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


def write_tables(path=PARAMETERS_DOC) -> bool:
    """Replace the generated parameter tables in ``path`` (between the markers); True if
    changed."""
    from pathlib import Path
    path = Path(path)
    text = path.read_text()
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f'{head}{START}\n{params_table()}{END}{tail}'
    if new != text:
        path.write_text(new)
        return True
    return False


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] != ['params']:
        print(f'usage: python -m rover_control.tools.docs params [--write [{PARAMETERS_DOC}]]',
              file=sys.stderr)
        return 2
    if argv[1:2] == ['--write']:
        path = argv[2] if len(argv) > 2 else PARAMETERS_DOC
        changed = write_tables(path)
        print(f'{path}: parameter tables ' + ('updated' if changed else 'already current'))
        return 0
    print(params_table())
    return 0


if __name__ == '__main__':
    sys.exit(main())
