"""Robust least squares: Levenberg-Marquardt with a Huber loss, within bounds (for the fit method)."""

from __future__ import annotations

import numpy as np

HUBER_PX = 2.0  # the robust loss turns linear beyond this many pixels


def levenberg_marquardt(
    evaluate,
    x0,
    lower,
    upper,
    max_iterations: int = 12,
    huber: float = HUBER_PX,
    tol: float = 1e-4,
    min_ratio: float = 0.0,
    plain: int = 0,
):
    """Robust (Huber, iteratively reweighted) Levenberg-Marquardt within bounds.

    ``evaluate(x, want_jac) -> (r, J or None)``. Each iteration solves the damped,
    reweighted normal equations (P x P, SciPy's Cholesky), so its cost is that of one
    Jacobian and one or two residual evaluations, whatever the number of residuals.
    A step whose relative gain is under ``tol`` ends the iterations where that gain is at least
    ``min_ratio`` times the one the reweighted linear model predicted for it: a small gain the
    model did not foresee (the start far from the minimum, the cost curving away) is no sign of
    convergence (0: every small gain ends them). The last ``plain`` residuals are squared as they
    are, never reweighted: a prior the robust loss must not cap.
    Returns (x, residual evaluations, robust cost after every accepted step).
    """
    from scipy.linalg import cho_factor, cho_solve

    def robust(r):
        n = len(r) - plain
        return 0.5 * (float(np.sum(huber_loss(r[:n], huber))) + float(np.sum(r[n:] ** 2)))

    x = np.clip(np.asarray(x0, float), lower, upper)
    r, J = evaluate(x, max_iterations > 0)  # no iteration: the cost alone (the sides check's)
    cost = robust(r)
    costs, evaluations, lam = [cost], 1, 1e-3
    for it in range(max_iterations):
        a = np.abs(r)
        w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
        w[len(w) - plain :] = 1.0
        A = J.T @ (w[:, None] * J)
        g = J.T @ (w * r)
        d = np.maximum(np.diag(A), 1e-9)
        model = 0.5 * float(np.sum(w * r * r))  # the reweighted linear model's cost at x
        accepted = False
        while lam < 1e8:
            dx = -cho_solve(cho_factor(A + lam * np.diag(d)), g)
            xn = np.clip(x + dx, lower, upper)
            rn, _ = evaluate(xn, False)
            evaluations += 1
            cn = robust(rn)
            if cn < cost:
                accepted = True
                break
            lam *= 5.0
        if not accepted:
            break
        gain = (cost - cn) / cost
        step = xn - x
        predicted = -float(g @ step) - 0.5 * float(step @ (A @ step))
        foreseen = gain >= min_ratio * predicted / max(model, 1e-300)
        x, cost, lam = xn, cn, max(lam / 3.0, 1e-7)
        costs.append(cost)
        if (gain < tol and foreseen) or it == max_iterations - 1:
            break
        r, J = evaluate(x, True)
        evaluations += 1
    return x, evaluations, costs


def huber_loss(r: np.ndarray, k: float = HUBER_PX) -> np.ndarray:
    a = np.abs(r) / k
    return k * k * np.where(a <= 1, a * a, 2 * a - 1)
