"""The ground a plan is made on: a plant course string (``rover_sim.terrain``'s syntax) as a
``Surface`` (``rover_control.vehicles.articulated_3d``) placed exactly as the plant lays the
course out.

Layout (as ``rover_sim.terrain.Terrain``): the rover starts at the world origin; the course's
features follow one another along +x from x = 0; 3 m of level ground lie behind the start and
after the last feature (``RUN_UP``); the course is ``width`` m wide, centred on y = 0. Only
courses of ``flat`` pieces (level, at z = 0) and at most one ``bspline:NAME`` patch (placed at
its x-start, raised by the level there, 0) can be planned on: any other feature (steps, slopes,
ditches...) is not a smooth surface the quasi-static models can place a vehicle on, and is
refused. A feature's ``@GROUND`` suffix does not change the shape and is ignored here.

Units: m. Pure (no rclpy, no pybullet); test_course checks the heights against the plant's.
"""

from __future__ import annotations

import math

from rover_control.model.bspline_terrain import load_terrain
from rover_control.vehicles.articulated_3d import PlaneSurface, SplineSurface

RUN_UP = 3.0          # m of level ground behind the start and after the course (rover_sim)
COURSE_WIDTH = 4.0    # m, the plant's terrain width (rover_sim.terrain.Terrain's default)


def course_surface(course: str, width: float = COURSE_WIDTH):
    """The ``Surface`` (world frame) of plant course ``course`` (module docstring): a
    ``PlaneSurface`` for flat pieces only, else a ``SplineSurface`` of its one B-spline patch,
    bounded as the plant's terrain. ValueError for any other feature or a malformed course."""
    x, patch = 0.0, None
    for item in (s.strip() for s in course.split(',')):
        if not item:
            continue
        item = item.partition('@')[0]               # the ground does not change the shape
        kind, _, arg = item.partition(':')
        if kind == 'flat':
            try:
                length = float(arg)
            except ValueError:
                raise ValueError(f'course {course!r}: {item!r}: flat takes a length') from None
            if not (math.isfinite(length) and length > 0):
                raise ValueError(f'course {course!r}: {item!r}: length must be positive')
            x += length
        elif kind == 'bspline':
            if patch is not None:
                raise ValueError(f'course {course!r}: at most one bspline patch can be '
                                 'planned on')
            spline = load_terrain(arg)
            sx0, sx1, _, _ = spline.bounds
            patch = (spline, x)
            x += sx1 - sx0
        else:
            raise ValueError(f'course {course!r}: {kind!r} cannot be planned on (only flat and '
                             'bspline features)')
    if x <= 0.0:
        raise ValueError(f'empty course {course!r}')
    extent = (-RUN_UP, x + RUN_UP, -width / 2.0, width / 2.0)
    if patch is None:
        return PlaneSurface(bounds=extent, name=course)
    return SplineSurface(patch[0], x_start=patch[1], level=0.0, extent=extent)
