"""Seed 001's symmetry closure of the quasi-static model of a two-axle vehicle.

No rclpy here. Units: forces N, friction coefficients dimensionless.

The quasi-static model (``rover_control.optimization.quasi_static``, seed 001 eqs. (9)-(10):
L X_f = W_ext and J^T X_f = Gamma with zero torque at the passive roll joint) gives m linear
rows ``A x = b`` in x = [N_1..N_4, T_1..T_4, L_1..L_4] (normal, longitudinal and lateral force
of each wheel in its contact frame): six wrench rows and one for the roll joint, 7 equations
for 12 unknowns. Seed 001 section 5 closes the remaining five by assuming a symmetric
behaviour across the vehicle, for the front axle (wheels 1, 2) and the rear axle (3, 4):

* equal longitudinal forces on each axle (eqs. (11)-(12))::

      T_1 = T_2,    T_3 = T_4

* equal longitudinal traction coefficients front and rear (eq. (13))::

      (T_1 + T_2) / (N_1 + N_2) = (T_3 + T_4) / (N_3 + N_4)

  bilinear; written g(x) = T_f N_r - T_r N_f = 0 (T_f = T_1 + T_2, N_f = N_1 + N_2, ...),
  the seed linearises it about the current normal forces: here Newton's method does exactly
  that at every iterate, dg = N_r dT_f + T_f dN_r - N_f dT_r - T_r dN_f, and repeats it to
  convergence (the linear rows hold exactly at every step, so 2-4 steps reach 1e-12 N);

* equal lateral forces on each axle (eqs. (14)-(15))::

      L_1 = L_2,    L_3 = L_4

Rolling resistance (seed 001: an irreversible force added to the external wrench) enters as
``rolling_resistance`` c (R_i = c N_i against the direction of travel ``direction``): the
contact's net tangential force is T_i - d c N_i, so the N columns of A take -d c times the T
columns (``with_rolling_resistance``); T_i stays the reversible force the wheel torque makes,
Gamma_i = r T_i, the force the friction ellipse bounds (seed 001: "the friction ellipse does
not account for irreversible forces").

The equations are numbered as the paper's OCR reads them (seed 001, section 5).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np


class ClosureError(ValueError):
    """The symmetry closure does not apply or has no solution; the message says why."""


@dataclass(frozen=True)
class ClosureSolution:
    """The closed quasi-static forces, per wheel in wheel order (N), and how well they hold.

    traction_coefficient: the common T/N of the two axles. residual: largest |row| of all
    12 equations (N or N m). iterations: Newton steps. condition: of the final Jacobian.
    """

    normal: np.ndarray
    traction: np.ndarray
    lateral: np.ndarray
    traction_coefficient: float
    residual: float
    iterations: int
    condition: float


def with_rolling_resistance(eq, coefficient: float, direction: float = 1.0):
    """``eq`` (an ``Equilibrium``) with rolling resistance c N_i against ``direction`` (+1
    forward travel, -1 backward) on every wheel: the N columns get -direction c times the T
    columns (module docstring). ``coefficient`` >= 0 (R / N, e.g. the mobility-number law's
    0.287 / M + 0.049)."""
    if not coefficient >= 0.0:
        raise ClosureError(f'rolling resistance coefficient must be >= 0, got {coefficient}')
    if coefficient == 0.0:
        return eq
    n = eq.n_wheels
    a = np.array(eq.matrix, dtype=float)
    a[:, :n] -= float(np.sign(direction) or 1.0) * coefficient * a[:, n:2 * n]
    return replace(eq, matrix=a, pattern=np.asarray(eq.pattern) | (np.abs(a) > 0.0))


def symmetry_closure_batch(matrix: np.ndarray, rhs: np.ndarray, weight, front: Sequence[int],
                           rear: Sequence[int], tolerance: float = 1e-10,
                           max_iterations: int = 20) -> tuple:
    """The closed model (module docstring) for P equilibria at once, by Newton's method.

    matrix (P, 7, 12), rhs (P, 7): the rows A x = b of four-wheel equilibria (x = [N, T, L]);
    weight (P,) N, the scale of the residuals; front, rear: the wheel indices of each axle.
    Returns (x (P, 12) N, converged (P,) bool, largest residual (P,) N or N m, Newton steps,
    final Jacobian (P, 12, 12) with its traction-coefficient row divided by the weight). A pose
    whose closed system is singular or that does not converge has converged False (its x is
    not meaningful).
    """
    matrix, rhs = np.asarray(matrix, dtype=float), np.asarray(rhs, dtype=float)
    p_count, _, cols = matrix.shape
    n = cols // 3
    (f1, f2), (r1, r2) = front, rear
    sym = np.zeros((4, cols))
    for row, (i, j, block) in enumerate(((f1, f2, 1), (r1, r2, 1), (f1, f2, 2), (r1, r2, 2))):
        sym[row, block * n + i], sym[row, block * n + j] = 1.0, -1.0
    lin = np.concatenate([matrix, np.broadcast_to(sym, (p_count, 4, cols))], axis=1)
    b = np.concatenate([rhs, np.zeros((p_count, 4))], axis=1)
    # Start: the linear rows with the traction split in proportion to equal loads (T_f = T_r).
    start = np.zeros(cols)
    start[[n + f1, n + f2]], start[[n + r1, n + r2]] = 1.0, -1.0
    jac = np.concatenate([lin, np.broadcast_to(start, (p_count, 1, cols))], axis=1)
    ok = np.ones(p_count, dtype=bool)

    def solve(a, y):
        try:
            return np.linalg.solve(a, y[..., None])[..., 0]
        except np.linalg.LinAlgError:         # a singular pose: solve them one by one
            out = np.zeros(y.shape)
            for k in range(a.shape[0]):
                try:
                    out[k] = np.linalg.solve(a[k], y[k])
                except np.linalg.LinAlgError:
                    ok[k] = False
            return out

    def traction_coefficient_row(x):
        nf, nr = x[:, f1] + x[:, f2], x[:, r1] + x[:, r2]
        tf, tr = x[:, n + f1] + x[:, n + f2], x[:, n + r1] + x[:, n + r2]
        grad = np.zeros((p_count, cols))
        grad[:, f1] = grad[:, f2] = -tr
        grad[:, r1] = grad[:, r2] = tf
        grad[:, n + f1] = grad[:, n + f2] = nr
        grad[:, n + r1] = grad[:, n + r2] = -nf
        return tf * nr - tr * nf, grad

    x = solve(jac, np.concatenate([b, np.zeros((p_count, 1))], axis=1))
    w = np.maximum(np.broadcast_to(np.asarray(weight, dtype=float), (p_count,)), 1e-9)
    worst = np.full(p_count, np.inf)
    steps = 0
    for steps in range(1, max_iterations + 1):
        g, grad = traction_coefficient_row(x)
        res = np.concatenate([np.einsum('pij,pj->pi', lin, x) - b, (g / w)[:, None]], axis=1)
        jac = np.concatenate([lin, (grad / w[:, None])[:, None, :]], axis=1)
        x = x - solve(jac, res)
        g, _ = traction_coefficient_row(x)
        worst = np.maximum(np.abs(np.einsum('pij,pj->pi', lin, x) - b).max(axis=1),
                           np.abs(g) / w)
        if np.all(worst <= tolerance * w):
            break
    ok &= np.isfinite(worst) & (worst <= tolerance * w)
    return x, ok, worst, steps, jac


def symmetry_closure(eq, front: Sequence[int], rear: Sequence[int], tolerance: float = 1e-10,
                     max_iterations: int = 20) -> ClosureSolution:
    """Solve seed 001's closed quasi-static model (module docstring) by Newton's method
    (``symmetry_closure_batch`` for the one equilibrium).

    Args:
        eq: the ``Equilibrium`` (its rows A x = b), of a four-wheel vehicle.
        front, rear: the wheel indices (left, right) of each axle.
        tolerance: stop when the largest residual is below tolerance times the weight.
    Raises ClosureError when the vehicle is not four-wheeled, the closed system is singular
    (its rows do not determine the forces) or Newton does not converge.
    """
    n = eq.n_wheels
    front, rear = tuple(int(k) for k in front), tuple(int(k) for k in rear)
    if n != 4 or sorted(front + rear) != [0, 1, 2, 3]:
        raise ClosureError(f'the symmetry closure needs four wheels on two axles, got {n} '
                           f'wheels and axles {front}, {rear}')
    a, b = np.asarray(eq.matrix, dtype=float), np.asarray(eq.rhs, dtype=float)
    m = a.shape[0]
    if m + 5 != 3 * n:
        raise ClosureError(f'{m} equilibrium rows + 5 closure rows do not make the {3 * n} '
                           f'unknowns determinate (a vehicle with one passive joint has 7)')
    weight = max(eq.weight, 1e-9)
    x, ok, worst, steps, jac = symmetry_closure_batch(a[None], b[None], weight, front, rear,
                                                      tolerance, max_iterations)
    cond = float(np.linalg.cond(jac[0]))
    if not np.isfinite(cond) or cond > 1e12:
        raise ClosureError(f'the closed system is singular (condition {cond:.3g}): its '
                           f'rows do not determine the contact forces')
    if not ok[0]:
        raise ClosureError(f'Newton did not converge in {max_iterations} steps (residual '
                           f'{worst[0]:.3g})')
    x = x[0]
    nf = x[front[0]] + x[front[1]]
    coefficient = float((x[n + front[0]] + x[n + front[1]]) / nf) if abs(nf) > 1e-12 \
        else float('nan')
    return ClosureSolution(normal=x[:n].copy(), traction=x[n:2 * n].copy(),
                           lateral=x[2 * n:].copy(), traction_coefficient=coefficient,
                           residual=float(worst[0]), iterations=steps, condition=cond)
