"""The four-bar fork (rover_control.vehicles.four_bar): Newton against the closed form, the
analytic Jacobian, the singularity where B, C, D are collinear, and the chosen design."""

from dataclasses import dataclass
import math
import re

import numpy as np
import pytest

from rover_control.vehicles import four_bar as fb
from rover_control.vehicles.four_bar import FORK, FORK_BRANCH, FORK_RANGE, FourBar, FourBarError

# A fork whose input cannot turn fully (not Grashof: 0.12 + 0.25 > 0.20 + 0.15): the loop folds
# (B, C, D collinear, |BD| = a2 - a3) at two inputs about p = 0 and closes about p = pi; and
# Chebyshev's lambda proportions 1 : 2.5 : 2.5 : 2 (a crank-rocker, the crank turns fully).
FOLDING = FourBar(a1=0.20, a2=0.25, a3=0.15, a4=0.12)
LAMBDA = FourBar(a1=0.05, a2=0.125, a3=0.125, a4=0.10)
BARS = [FORK, FOLDING, LAMBDA]

# The chosen design's figures as measured (stroke_figures, 401 inputs over FORK_RANGE).
STROKE = 0.20008           # m
STRAIGHTNESS = 2.776e-3    # m
PATH_TILT = 5.22           # deg
MIN_MARGIN = 0.7637


def angle_gap(a, b):
    return np.abs(np.remainder(np.asarray(a) - np.asarray(b) + np.pi, 2.0 * np.pi) - np.pi)


def inputs_over_feasible_range(bar, n=181):
    lo, hi = bar.feasible_range(-math.radians(100.0))
    if not math.isfinite(lo):
        return np.linspace(-math.pi, math.pi, n, endpoint=False)
    pad = 1e-6 * (hi - lo)
    return np.linspace(lo + pad, hi - pad, n)


@pytest.mark.parametrize('bar', BARS, ids=['fork', 'folding', 'lambda'])
def test_newton_matches_the_closed_form_on_both_branches(bar):
    p_values = inputs_over_feasible_range(bar)
    for p in p_values:
        (q1, s1), (q2, s2) = bar.closed_form(p, 1), bar.closed_form(p, -1)
        assert np.sign(math.sin(p + q1 - s1)) == 1 and np.sign(math.sin(p + q2 - s2)) == -1
        # start a fifth of the way towards the other branch (and 0.1 rad off at most)
        dq = min(0.1, 0.2 * float(angle_gap(q1, q2)))
        ds = min(0.1, 0.2 * float(angle_gap(s1, s2)))
        for branch, (q, s) in ((1, (q1, s1)), (-1, (q2, s2))):
            assert np.max(np.abs(bar.residual(p, q, s))) < 1e-12
            qn, sn = bar.solve(p, (q + dq, s - ds))
            where = (math.degrees(p), branch)
            assert angle_gap(qn, q) < 1e-9 and angle_gap(sn, s) < 1e-9, where
    q, s = bar.closed_form(p_values, 1)       # the array form agrees with the scalar one
    assert angle_gap(q[7], bar.closed_form(p_values[7], 1)[0]) < 1e-12


@pytest.mark.parametrize('bar', BARS, ids=['fork', 'folding', 'lambda'])
def test_analytic_jacobian_and_rates_match_finite_differences(bar):
    rng = np.random.default_rng(3)
    h = 1e-6
    for p, q, s in rng.uniform(-math.pi, math.pi, (20, 3)):
        fd = np.column_stack([(bar.residual(p, q + h, s) - bar.residual(p, q - h, s)) / (2 * h),
                              (bar.residual(p, q, s + h) - bar.residual(p, q, s - h)) / (2 * h)])
        np.testing.assert_allclose(bar.jacobian(p, q, s), fd, atol=1e-9)
        fd_p = (bar.residual(p + h, q, s) - bar.residual(p - h, q, s)) / (2 * h)
        np.testing.assert_allclose(bar.input_column(p, q, s), fd_p, atol=1e-9)
    # (dq/dp, ds/dp) along the assembled loop against differences of the closed form
    for p in inputs_over_feasible_range(bar, 13)[1:-1]:
        for branch in (1, -1):
            q, s = bar.closed_form(p, branch)
            up, down = bar.closed_form(p + h, branch), bar.closed_form(p - h, branch)
            fd = np.remainder(np.subtract(up, down) + np.pi, 2 * np.pi) - np.pi
            np.testing.assert_allclose(bar.rates(p, q, s), fd / (2 * h), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize('bar', BARS, ids=['fork', 'folding', 'lambda'])
def test_determinant_is_a2_a3_sin_p_plus_q_minus_s(bar):
    rng = np.random.default_rng(4)
    for p, q, s in rng.uniform(-math.pi, math.pi, (50, 3)):
        det = np.linalg.det(bar.jacobian(p, q, s))
        assert det == pytest.approx(bar.a2 * bar.a3 * math.sin(p + q - s), abs=1e-15)
        assert bar.determinant(p, q, s) == pytest.approx(det, abs=1e-15)
        assert bar.singularity_margin(p, q, s) == pytest.approx(abs(math.sin(p + q - s)))


def rocker_driven(bar, s, sign):
    """(p, q) with the rocker at angle s: B where the circle about A (radius a1) meets the
    circle about C (radius a2), on side ``sign`` of AC; None where they do not meet."""
    c = np.array([0.0, bar.a4]) + bar.a3 * np.array([math.sin(s), math.cos(s)])
    dist = math.hypot(*c)
    along = (bar.a1 ** 2 - bar.a2 ** 2 + dist ** 2) / (2.0 * dist)
    if along ** 2 > bar.a1 ** 2:
        return None
    e = c / dist
    b = along * e + sign * math.sqrt(bar.a1 ** 2 - along ** 2) * np.array([-e[1], e[0]])
    p = math.atan2(b[0], b[1])
    return p, math.atan2(c[0] - b[0], c[1] - b[1]) - p


def test_singularity_where_b_c_d_are_collinear():
    """Drive the loop by the rocker angle s, past the inputs where p turns back: along that
    curve det J changes sign; bisection finds the root, and there B, C, D are collinear."""
    bar = FOLDING
    found = []
    for sign in (1, -1):
        grid = np.linspace(-math.pi, math.pi, 721)
        loops = [rocker_driven(bar, s, sign) for s in grid]
        det = [None if loop is None else bar.determinant(*loop, s)
               for loop, s in zip(loops, grid)]
        for k in range(len(grid) - 1):
            if det[k] is None or det[k + 1] is None or det[k] * det[k + 1] > 0:
                continue
            lo, hi = grid[k], grid[k + 1]
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                p, q = rocker_driven(bar, mid, sign)
                if bar.determinant(p, q, mid) * det[k] > 0:
                    lo = mid
                else:
                    hi = mid
            s = 0.5 * (lo + hi)
            p, q = rocker_driven(bar, s, sign)
            assert np.max(np.abs(bar.residual(p, q, s))) < 1e-12
            a, b, c, d, _ = bar.points(p, q, s)
            cross = (c - b)[0] * (d - c)[1] - (c - b)[1] * (d - c)[0]
            assert abs(cross) / (bar.a2 * bar.a3) < 1e-9      # B, C, D on one line
            found.append(p)
    singular = bar.singular_inputs()
    assert singular.size == 2
    assert len(found) >= 2
    for p in found:
        assert np.min(angle_gap(p, singular)) < 1e-9
    # at a singular input the two branches meet, just beyond it the loop cannot close
    lo, hi = bar.feasible_range(math.pi)
    for edge, outside in ((lo, lo - 1e-4), (hi, hi + 1e-4)):
        assert np.min(angle_gap(edge, singular)) < 1e-12
        (q1, s1), (q2, s2) = bar.closed_form(edge, 1), bar.closed_form(edge, -1)
        assert angle_gap(q1, q2) < 1e-6 and angle_gap(s1, s2) < 1e-6
        assert bar.singularity_margin(edge, q1, s1) < 1e-6
        with pytest.raises(FourBarError, match='cannot close'):
            bar.closed_form(outside, 1)
    # the chosen fork is a crank-rocker: no input folds it, the margin holds over a full turn
    assert FORK.singular_inputs().size == 0
    p = np.linspace(-math.pi, math.pi, 3601)
    q, s = FORK.closed_form(p, FORK_BRANCH)
    assert np.min(np.abs(np.sin(p + q - s))) > math.sin(math.radians(27.0))


def test_trace_follows_a_branch_and_refuses_to_step_through_the_singularity():
    bar = FOLDING
    lo, hi = bar.feasible_range(math.pi)
    mid = 0.5 * (lo + hi)
    for branch in (1, -1):
        p_values = np.linspace(mid, hi - 0.05, 50)
        q, s = bar.trace(p_values, bar.closed_form(mid, branch))
        q_ref, s_ref = bar.closed_form(p_values, branch)
        assert np.max(angle_gap(q, q_ref)) < 1e-9 and np.max(angle_gap(s, s_ref)) < 1e-9
        # on through the fold, decreasing and increasing p, with no margin threshold
        for p_values in (np.linspace(mid, hi + 0.05, 80), np.linspace(mid, lo - 0.05, 80)):
            with pytest.raises(FourBarError) as info:
                bar.trace(p_values, bar.closed_form(mid, branch), min_margin=0.0)
            named = float(re.search(r'p = (-?[\d.]+) deg', str(info.value)).group(1))
            edge = hi if p_values[-1] > mid else lo
            assert abs(math.radians(named) - edge) < 2.0 * abs(p_values[1] - p_values[0])
        # with a margin threshold it stops where the margin drops below it
        with pytest.raises(FourBarError, match='margin') as info:
            bar.trace(np.linspace(mid, hi, 200), bar.closed_form(mid, branch),
                      min_margin=fb.MARGIN)
        named = math.radians(float(re.search(r'p = (-?[\d.]+) deg', str(info.value)).group(1)))
        q, s = bar.closed_form(named, branch)
        assert bar.singularity_margin(named, q, s) < fb.MARGIN
    # the fork traced over its stroke with the design's margin as threshold
    p_values = np.linspace(*FORK_RANGE, 91)
    q, s = FORK.trace(p_values, FORK.closed_form(FORK_RANGE[0], FORK_BRANCH),
                      min_margin=fb.MARGIN)
    assert np.max(angle_gap(q, FORK.closed_form(p_values, FORK_BRANCH)[0])) < 1e-9
    with pytest.raises(FourBarError, match='monotonic'):
        FORK.trace([0.0, 0.1, 0.05], (0.0, 0.0))


def test_trace_refuses_a_solution_on_the_other_branch():
    """Newton landing on the other assembly (as a long step next to a fold can) flips the
    sign of det J: trace names the step instead of carrying on along the wrong branch."""
    @dataclass(frozen=True)
    class Jumping(FourBar):
        def solve(self, p, guess, tol=1e-12, max_iter=50):
            return self.closed_form(p, 1 if p < 3.5 else -1)

    bar = Jumping(FOLDING.a1, FOLDING.a2, FOLDING.a3, FOLDING.a4)
    p_values = np.linspace(3.0, 4.0, 11)
    with pytest.raises(FourBarError, match='changed sign') as info:
        bar.trace(p_values, FOLDING.closed_form(3.0, 1), min_margin=0.0)
    assert 'between p = 194.8' in str(info.value) and 'and 200.5' in str(info.value)


def test_closed_form_refuses_where_the_loop_cannot_close():
    with pytest.raises(FourBarError, match='cannot close'):
        FOLDING.closed_form(0.0, 1)          # inside the folds: |BD| < a2 - a3
    assert not np.any(FOLDING.closes(np.linspace(-0.3, 0.3, 7)))
    assert np.all(FOLDING.closes(np.linspace(0.5, 2 * math.pi - 0.5, 7)))
    short = FourBar(a1=0.3, a2=0.05, a3=0.05, a4=0.05)   # a2 + a3 < a1 - a4: never closes
    assert not np.any(short.closes(np.linspace(-math.pi, math.pi, 73)))
    with pytest.raises(FourBarError, match='cannot close'):
        short.closed_form(np.linspace(-1.0, 1.0, 5), -1)
    with pytest.raises(FourBarError):
        short.solve(0.3, (0.0, 0.0))
    with pytest.raises(FourBarError, match='branch'):
        FORK.closed_form(-1.7, 0)
    with pytest.raises(FourBarError):
        FourBar(a1=0.1, a2=-0.2, a3=0.1, a4=0.1)


def test_chosen_design_figures_and_constraints():
    f = fb.stroke_figures(FORK, FORK_RANGE, FORK_BRANCH)
    assert f.stroke == pytest.approx(STROKE, abs=2e-5)
    assert f.stroke >= fb.STROKE - 1e-4
    assert f.straightness == pytest.approx(STRAIGHTNESS, abs=2e-5)
    assert f.straightness_ratio == pytest.approx(STRAIGHTNESS / STROKE, rel=1e-2)
    assert math.degrees(f.path_tilt) == pytest.approx(PATH_TILT, abs=0.02)
    assert f.min_margin == pytest.approx(MIN_MARGIN, abs=1e-3) and f.min_margin >= fb.MARGIN
    assert f.monotonic
    # straightness by definition: half the horizontal spread of X over the stroke
    x = FORK.coupler_curve(np.linspace(*FORK_RANGE, 2001), FORK_BRANCH)
    assert 0.5 * np.ptp(x[:, 0]) == pytest.approx(f.straightness, abs=1e-6)
    assert np.ptp(x[:, 1]) == pytest.approx(f.stroke, abs=1e-6)
    tangent = np.gradient(x, axis=0)
    tilt = np.max(np.arctan2(np.abs(tangent[:, 0]), np.abs(tangent[:, 1])))
    assert math.degrees(tilt) == pytest.approx(math.degrees(f.path_tilt), abs=0.01)
    # packaging: links, box (to the 0.1 mm rounding of the lengths), X leading every joint
    for length in (FORK.a1, FORK.a2, FORK.a3, FORK.a4):
        assert fb.LINKS[0] <= length <= fb.LINKS[1]
    x0, x1, z0, z1 = FORK.envelope(np.linspace(*FORK_RANGE, 401), FORK_BRANCH)
    assert x1 - x0 <= fb.BOX[0] + 1e-4 and z1 - z0 <= fb.BOX[1] + 1e-4
    for p in np.linspace(*FORK_RANGE, 31):
        pose = fb.fork_pose(p)
        ahead = pose.points['X'][0] - max(v[0] for k, v in pose.points.items() if k != 'X')
        assert ahead >= fb.LEAD - 1e-4


def test_design_fork_refinement_finds_fork_again():
    design = fb.design_fork()
    assert design.branch == FORK_BRANCH and design.p_range == FORK_RANGE
    got = np.array([design.bar.a1, design.bar.a2, design.bar.a3, design.bar.a4])
    np.testing.assert_allclose(got, [FORK.a1, FORK.a2, FORK.a3, FORK.a4], atol=1e-4)
    assert design.figures.straightness <= STRAIGHTNESS + 1e-5
    assert design.figures.stroke >= fb.STROKE - 1e-6
    assert design.figures.min_margin >= fb.MARGIN - 1e-6


def test_seed_claim_is_not_reachable_with_the_margin():
    """0.20 m over the seed's 20 degrees: the most any fork gives with the margin and the
    link limits, refined from the best of a 16-start search (docs/design.md, "The five-wheel
    rover")."""
    stroke, design = fb.max_stroke(fb.SEED_RANGE, starts=[0.2131, 0.3000, 0.0927, 0.0300],
                                   combos=[(1, -1)])
    assert stroke == pytest.approx(0.1367, abs=1e-3) and stroke < fb.STROKE
    assert design.figures.min_margin == pytest.approx(fb.MARGIN, abs=1e-4)   # margin binds
    assert max(design.bar.a1, design.bar.a2, design.bar.a3) == pytest.approx(fb.LINKS[1])
    with pytest.raises(FourBarError, match='no fork meets'):
        fb.design_fork(fb.SEED_RANGE)


def test_pose_for_the_vehicle_file():
    p0 = fb.nominal_input()
    assert FORK_RANGE[0] < p0 < FORK_RANGE[1]
    z = FORK.coupler_curve(np.linspace(*FORK_RANGE, 401), FORK_BRANCH)[:, 1]
    pose = fb.fork_pose(p0)
    pts = pose.points
    assert pts['X'][1] - z.min() == pytest.approx(0.1 * np.ptp(z), abs=1e-9)
    np.testing.assert_allclose(pts['A'], [0.0, 0.0])
    np.testing.assert_allclose(pts['D'], [0.0, FORK.a4])
    assert np.linalg.norm(pts['B'] - pts['A']) == pytest.approx(FORK.a1)
    assert np.linalg.norm(pts['C'] - pts['B']) == pytest.approx(FORK.a2)
    assert np.linalg.norm(pts['C'] - pts['D']) == pytest.approx(FORK.a3)
    np.testing.assert_allclose(pts['C'], 0.5 * (pts['B'] + pts['X']), atol=1e-12)
    # the joint angles rebuild the points along the tree chassis -> A -> B -> X, -> D -> C
    u = (lambda t: np.array([math.sin(t), math.cos(t)]))
    np.testing.assert_allclose(FORK.a1 * u(pose.p), pts['B'], atol=1e-12)
    np.testing.assert_allclose(pts['B'] + 2 * FORK.a2 * u(pose.p + pose.q), pts['X'],
                               atol=1e-12)
    np.testing.assert_allclose(pts['D'] + FORK.a3 * u(pose.s), pts['C'], atol=1e-12)
    assert pose.margin == pytest.approx(abs(math.sin(pose.angle_c)))
    stop = fb.stops()
    # the stroke's top, and FORK_DROOP past its bottom (the wheel is lowest at p = -55 deg)
    assert (stop['p_min'], stop['p_max']) == (FORK_RANGE[0], FORK_RANGE[1] + fb.FORK_DROOP)
    assert stop['min_margin'] >= fb.MARGIN and stop['singular_inputs'] == ()
    lo_c, hi_c = stop['angle_c_range']
    assert lo_c <= fb.fork_pose(p0).angle_c <= hi_c


def test_main_writes_the_figure(tmp_path, capsys):
    out = tmp_path / 'fork.png'
    assert fb.main(['--plot', str(out)]) == 0
    assert out.stat().st_size > 20000
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = capsys.readouterr().out
    assert 'straightness 2.78 mm' in text and 'branch -1' in text
