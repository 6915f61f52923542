"""Where the package's config files are, however it was installed.

``config/vehicles/<name>.yaml``: the vehicle descriptions (``vehicle_path``, ``vehicles``);
``config/terrains/<name>.yaml``: the B-spline terrain patches (``terrain_path``);
``config/nodes/<node>.yaml``: each node's shipped params file (``node_config``,
``node_parameters``), keyed ``/**`` so that it applies under any namespace.

Looked up in order: the name as a path; the colcon/ament install (share/rover_control/config,
found through the ament index when it is importable); the pip install prefix
(sys.prefix/share/rover_control/config); the source checkout (config/ next to the package).
"""

from __future__ import annotations

import os
from pathlib import Path
import sys

PACKAGE = 'rover_control'


def config_dirs() -> list:
    """Candidate config directories, most specific first."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:  # noqa: BLE001 - no ament index (pip install): try the others
        pass
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    dirs.append(Path(__file__).resolve().parents[2] / 'config')
    return dirs


def config_path(name: str) -> Path:
    """Absolute path of config file ``name`` (a path, or a file name in the package config)."""
    p = Path(os.path.expanduser(name))
    if p.is_file():
        return p.resolve()
    tried = [str(p)]
    for d in config_dirs():
        candidate = d / name
        if candidate.is_file():
            return candidate.resolve()
        tried.append(str(candidate))
    raise FileNotFoundError(f'config file {name!r} not found; looked in: ' + ', '.join(tried))


def _named_file(folder: str, name: str) -> Path:
    """``name`` as a path to a file, else the file ``<folder>/<name>[.yaml]`` of the config."""
    p = Path(os.path.expanduser(name))
    if p.is_file():
        return p.resolve()
    return config_path(f'{folder}/{name if name.endswith(".yaml") else name + ".yaml"}')


def vehicle_path(name: str) -> Path:
    """The description file of vehicle ``name``: a path to a YAML file, or the name of a file in
    ``config/vehicles/`` (with or without ``.yaml``)."""
    return _named_file('vehicles', name)


def terrain_path(name: str) -> Path:
    """The file of B-spline terrain ``name``: a path to a YAML file, or the name of a file in
    ``config/terrains/`` (with or without ``.yaml``)."""
    return _named_file('terrains', name)


def vehicles() -> list:
    """Names of the vehicles in the first config directory that has any (sorted)."""
    for d in config_dirs():
        found = sorted(p.stem for p in (d / 'vehicles').glob('*.yaml'))
        if found:
            return found
    return []


def node_config(node: str) -> Path:
    """The shipped params file of ``node`` (``config/nodes/<node>.yaml``)."""
    return config_path(f'nodes/{node}.yaml')


def node_parameters(node: str, name: str = '') -> dict:
    """The ``ros__parameters`` of params file ``name`` (default ``nodes/<node>.yaml``) that apply
    to ``node`` (no namespace): those under ``/**`` (the shipped files' key: any node, any
    namespace), ``/**/<node>``, ``<node>`` and ``/<node>``, merged in that order."""
    import yaml
    with open(config_path(name) if name else node_config(node)) as f:
        cfg = yaml.safe_load(f) or {}
    out = {}
    for key in ('/**', f'/**/{node}', node, f'/{node}'):
        out.update((cfg.get(key) or {}).get('ros__parameters', {}))
    return out
