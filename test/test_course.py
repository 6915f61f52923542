"""The planner's ground (rover_control.planning.course) against the plant's terrain
(rover_sim.terrain): the same heights where the plant lays the course out, and a clear error
for what cannot be planned on."""

import numpy as np
import pytest

from rover_control.planning.course import course_surface
from rover_sim.terrain import Terrain


@pytest.mark.parametrize('course', ['flat:1,bspline:saddle,flat:3',
                                    'flat:0.3,bspline:random_patch,flat:2',
                                    'flat:2@lete_sand,bspline:valley_ridge@rigid,flat:1',
                                    'flat:4'])
def test_heights_match_the_plant(course):
    surface, terrain = course_surface(course), Terrain(course)
    x0, x1, y0, y1 = surface.bounds
    assert (x0, x1) == pytest.approx((-3.0, terrain.x_end))
    assert (y0, y1) == pytest.approx((-terrain.width / 2, terrain.width / 2))
    rng = np.random.default_rng(3)
    xs = rng.uniform(x0, x1, 400)
    ys = rng.uniform(y0 + 0.05, y1 - 0.05, 400)
    ours = surface.derivatives(xs, ys)[0]
    plant = np.array([terrain.height(x, y) for x, y in zip(xs, ys)])
    # the plant's heightfield is the spline triangulated at 0.01 m: under 0.1 mm from it
    assert np.max(np.abs(ours - plant)) < 5e-4, (course, np.max(np.abs(ours - plant)))
    assert np.ptp(plant) > 0.01 or course == 'flat:4'      # the comparison saw the relief


@pytest.mark.parametrize('course, why', [('flat:1,step:0.1,flat:1', 'cannot be planned on'),
                                         ('flat:1,bspline:saddle,bspline:saddle',
                                          'at most one'),
                                         ('flat:-1', 'positive'), ('flat:x', 'length'),
                                         ('', 'empty')])
def test_what_cannot_be_planned_on_is_refused(course, why):
    with pytest.raises(ValueError, match=why):
        course_surface(course)
