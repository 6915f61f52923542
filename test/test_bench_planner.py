"""rover_bench planner: its terrains and route, the friction it picks, and the bookkeeping of
the goals (plans only; driving is test_goal's)."""

import argparse

import numpy as np

from rover_control.model.bspline_terrain import terrain_from_dict
from rover_control.tools.bench import planner as bench


def test_terrains_are_seeded_level_at_the_ends_and_the_route_stays_on_them():
    a, b = terrain_from_dict(bench.terrain(3, 0.16)), terrain_from_dict(bench.terrain(3, 0.16))
    x0, x1, y0, y1 = a.bounds
    assert (x1 - x0, y1 - y0) == (5.0, 4.0)
    xs, ys = np.meshgrid(np.linspace(x0, x1, 50), np.linspace(y0, y1, 40))
    assert np.array_equal(a.height(xs, ys), b.height(xs, ys))
    assert np.max(np.abs(a.height(xs, ys))) > 0.05
    assert np.max(np.abs(a.height(np.full(40, x0), np.linspace(y0, y1, 40)))) < 1e-9
    assert np.max(np.abs(a.height(np.full(40, x1), np.linspace(y0, y1, 40)))) < 1e-9
    way = bench.route(3)
    assert [w[0] for w in way] == list(bench.ROUTE_X)
    assert all(abs(w[1]) <= bench.SIDE for w in way) and way == bench.route(3)


def test_a_counted_terrain_gets_a_friction_where_the_nominal_path_is_rejected(tmp_path):
    args = argparse.Namespace(amplitude=0.16, gap=0.8, vehicle='rocker_bogie_6w',
                              no_plant=True)
    r = bench.evaluate(0, args, tmp_path)
    assert 'skipped' not in r, r
    assert r['u_least_risk'] <= 0.8 * r['u_nominal']
    limit = r['friction'] * 0.9                                # the planner's margin 0.1
    assert r['u_least_risk'] < limit < r['u_nominal'] and r['nominal_breaks_limit']
    assert r['nominal_status'] != 'feasible'     # rejected, or evaluated and unable to win
    assert r['plan']['peak_friction_use'] <= limit
    assert r['planning']['candidates'] >= 100
    s = bench._summary([r], no_plant=True)
    assert s['terrains'] == 1 and s['nominal_breaks_limit'] == 1 and s['planned'] == 1
    assert '| 0 |' in bench._table({'summary': s, 'amplitude_m': 0.16, 'skipped': [],
                                    'vehicle': 'rocker_bogie_6w', 'terrains': [r]})
