"""``rover_bench``: run one sub-benchmark (or all) and print its table, then one JSON line.

Each sub-benchmark is a module in rover_control.tools.bench exposing
``add_arguments(parser)`` and ``run(args) -> (table_text, figures_dict)``.
The last line printed is always ``json.dumps(figures)`` so scripts can parse it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time

# name -> module; listed here so `rover_bench --help` shows them all.
BENCHMARKS = {
    'plant': 'rover_control.tools.bench.plant',
    'kinematics': 'rover_control.tools.bench.kinematics',
    'contact_angles': 'rover_control.tools.bench.contact_angles',
    'traction': 'rover_control.tools.bench.traction',
    'torque': 'rover_control.tools.bench.torque',
    'climb': 'rover_control.tools.bench.climb',
    'pipeline': 'rover_control.tools.bench.pipeline',
    'soil': 'rover_control.tools.bench.soil',
    'planner': 'rover_control.tools.bench.planner',
}


def name_list(text: str, allowed, what: str) -> list:
    """A comma-separated command-line list of names, each checked against ``allowed``; an
    unknown one ends the benchmark with a one-line message naming the choices."""
    names = [n.strip() for n in text.split(',') if n.strip()]
    for n in names:
        if n not in allowed:
            raise SystemExit(f'unknown {what} {n!r}; one of {list(allowed)}')
    return names


def _load(name: str):
    try:
        return importlib.import_module(BENCHMARKS[name])
    except ModuleNotFoundError as exc:
        if exc.name == BENCHMARKS[name]:
            return None
        raise


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='rover_bench', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='name', required=True)
    available = {}
    for name in BENCHMARKS:
        module = _load(name)
        if module is None:
            continue
        available[name] = module
        p = sub.add_parser(name, help=(module.__doc__ or '').strip().splitlines()[0])
        module.add_arguments(p)
    sub.add_parser('all', help='every benchmark above, with default arguments')
    args = parser.parse_args(argv)
    names = list(available) if args.name == 'all' else [args.name]
    figures = {}
    for name in names:
        module = available[name]
        if args.name == 'all':
            p = argparse.ArgumentParser()
            module.add_arguments(p)
            sub_args = p.parse_args([])
        else:
            sub_args = args
        t0 = time.perf_counter()
        table, result = module.run(sub_args)
        result['wall_time_s'] = round(time.perf_counter() - t0, 2)
        print(f'== rover_bench {name}')
        print(table, flush=True)
        figures[name] = result
    out = figures[names[0]] if len(names) == 1 else figures
    print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == '__main__':
    sys.exit(main())
