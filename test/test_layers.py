"""The import layers (docs/design.md, "Package layers"): each layer of rover_control imports only
the layers below it, and the plant (rover_sim) only the vehicle model and the ROS plumbing, so
that it can stand in for hardware without the controllers it tests.

Every import statement of every module counts, also those inside functions (parsed, not run).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# layer -> the layers of rover_control it may import (itself included)
_BELOW = {'model', 'vehicles', 'contact'}      # what every algorithm layer may build on
ALLOWED = {
    'model': {'model'},
    'vehicles': {'model', 'vehicles'},
    'contact': {'model', 'contact'},
    'estimation': _BELOW | {'estimation'},
    'control': _BELOW | {'estimation', 'control'},
    'optimization': _BELOW | {'optimization'},
    'planning': _BELOW | {'estimation', 'control', 'optimization', 'planning'},
    'ros': {'model', 'ros'},
    'nodes': _BELOW | {'estimation', 'control', 'optimization', 'planning', 'ros', 'nodes'},
    'tools': _BELOW | {'estimation', 'control', 'optimization', 'planning', 'ros', 'nodes',
                       'tools', 'rover_sim'},
}
SIM_ALLOWED = {'model', 'ros', 'contact'}   # what rover_sim may import of rover_control


def modules():
    """(path relative to ROOT, its package, its layer) of every module."""
    out = []
    for path in sorted((ROOT / 'rover_control').rglob('*.py')) + sorted(
            (ROOT / 'rover_sim').rglob('*.py')):
        rel = path.relative_to(ROOT)
        parts = rel.parts
        layer = parts[1] if parts[0] == 'rover_control' and len(parts) > 2 else None
        out.append((rel, parts[0], layer))
    return out


def imported(path: Path) -> set:
    """Dotted names of every module ``path`` imports (absolute; relative ones resolved)."""
    package = '.'.join(path.relative_to(ROOT).with_suffix('').parts[:-1])
    return imported_by(path.read_text(), package, str(path))


def imported_by(source: str, package: str, where: str = '<source>') -> set:
    """Dotted names of every module ``source``, a module of ``package``, imports."""
    tree = ast.parse(source, where)
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            names.add(mod)
            names.update(f'{mod}.{a.name}' for a in node.names)   # `from pkg import module`
    return names


def layer_of(name: str):
    """('rover_control', layer) / ('rover_sim', None) for one of ours, else None."""
    parts = name.split('.')
    if parts[0] == 'rover_sim':
        return ('rover_sim', None)
    if parts[0] == 'rover_control' and len(parts) > 1 and parts[1] in ALLOWED:
        return ('rover_control', parts[1])
    return None


def test_every_module_is_in_a_layer():
    stray = [str(rel) for rel, pkg, layer in modules()
             if pkg == 'rover_control' and layer is None and rel.name != '__init__.py']
    unknown = sorted({layer for _, pkg, layer in modules()
                      if pkg == 'rover_control' and layer is not None} - set(ALLOWED))
    assert not stray and not unknown, (stray, unknown)


@pytest.mark.parametrize('rel,pkg,layer', modules(), ids=lambda v: str(v))
def test_imports_stay_in_the_layers_below(rel, pkg, layer):
    bad = []
    for name in sorted(imported(ROOT / rel)):
        target = layer_of(name)
        if target is None:
            continue
        tpkg, tlayer = target
        if pkg == 'rover_sim':
            ok = tpkg == 'rover_sim' or tlayer in SIM_ALLOWED
        elif layer is None:          # rover_control/__init__.py
            ok = False
        else:
            ok = (tlayer if tpkg == 'rover_control' else tpkg) in ALLOWED[layer]
        if not ok:
            bad.append(name)
    assert not bad, f'{rel} ({pkg} {layer or ""}) imports {bad} above its layer'


def test_the_layer_test_sees_a_violation():
    """The parser finds imports inside functions and relative ones (the test can fail)."""
    names = imported_by('def f():\n    from rover_control.control import traction\n'
                        'from ..nodes import kinematics_node\n', 'rover_control.model')
    assert 'rover_control.control.traction' in names
    assert 'rover_control.nodes.kinematics_node' in names
    assert layer_of('rover_control.control.traction') == ('rover_control', 'control')
