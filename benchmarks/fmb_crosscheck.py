"""An independent cross-check of ``free-matrix`` two-sided on the benchmark, written from
docs/certificate-conditions.md with cvxpy only (no jaxdelay), and the same with [x; ẋ] inside the Q integrals.

A = diag(−2, −0.9), A_h = [[−1, 0], [−1, −1]], |ḣ| ≤ μ. The LMI of the free-matrix section (split state
ξ = [x; ∫_{I_a} x/h; ∫_{I_b} x/h], the free-matrix bound on both pieces, corners (α, ḣ) ∈ {0, 1} × {−μ, μ}) is
built directly at each h (no congruence, no coefficients), and h bisected to 1e-3 relative. "augmented"
replaces x'Q₁x, x'Q₂x in the integrals by η'Q₁η, η'Q₂η with η = [x; ẋ] (ẋ(t−h(t)), ẋ(t−h) free entries of ζ).
The values printed are Clarabel's feasibility, **not** exactly verified certificates: a check of the
package's builder (benchmarks/bl_benchmark.py certifies) and an experiment, nothing more. Run:

    python benchmarks/fmb_crosscheck.py 0.5[,0.8,...]
"""
import sys

import cvxpy as cp
import numpy as np

A = np.diag([-2.0, -0.9])
Ah = np.array([[-1.0, 0.0], [-1.0, -1.0]])
n = 2
names = ["x0", "x1", "x2", "a0", "b0", "y1", "y2"]
k = len(names) * n


def E(nm):
    M = np.zeros((n, k))
    i = names.index(nm)
    M[:, i * n:(i + 1) * n] = np.eye(n)
    return M


def he(X):
    return X + X.T


def feasible(h, mu_lo, mu_hi, aug=True, eps=1e-7):
    """Clarabel finds the LMI feasible at h (``aug``: with [x; ẋ] in the Q integrals); a solver error is False."""
    P = cp.Variable((3*n, 3*n), symmetric=True)
    m = 2*n if aug else n
    Q1 = cp.Variable((m, m), symmetric=True)
    Q2 = cp.Variable((m, m), symmetric=True)
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n), symmetric=True)
    Z = {p: cp.Variable((6*n, 6*n), symmetric=True) for p in "ab"}
    N = {p: cp.Variable((6*n, n)) for p in "ab"}
    xd0 = A @ E("x0") + Ah @ E("x1")
    cons = [P >> eps*np.eye(3*n), S >> eps*np.eye(n)]
    Rpad = R if not aug else cp.bmat([[R, np.zeros((n, n))], [np.zeros((n, n)), np.zeros((n, n))]])
    cons += [Q1 + Rpad >> eps*np.eye(m), Q2 + Rpad >> eps*np.eye(m)]
    for p in "ab":
        cons.append(cp.bmat([[Z[p], N[p]], [N[p].T, S]]) >> 0)
    eta0 = np.vstack([E("x0"), xd0]) if aug else E("x0")
    eta1 = np.vstack([E("x1"), E("y1")]) if aug else E("x1")
    eta2 = np.vstack([E("x2"), E("y2")]) if aug else E("x2")
    for alpha in (0.0, 1.0):
        for hd in (mu_lo, mu_hi):
            xi = np.vstack([E("x0"), alpha*E("a0"), (1-alpha)*E("b0")])
            xid = np.vstack([xd0, (E("x0") - (1-hd)*E("x1"))/h, ((1-hd)*E("x1") - E("x2"))/h])
            M = he(xi.T @ P @ xid)
            M = M + eta0.T @ Q1 @ eta0 + (1-hd) * (eta1.T @ (Q2 - Q1) @ eta1) - eta2.T @ Q2 @ eta2
            M = M + E("x0").T @ R @ E("x0") - E("x2").T @ R @ E("x2")
            M = M + h*h * (xd0.T @ S @ xd0)
            for p, w, (hi, lo, me) in (("a", alpha, ("x0", "x1", "a0")), ("b", 1-alpha, ("x1", "x2", "b0"))):
                Ep = np.vstack([E(hi), E(lo), E(me)])
                p1 = E(hi) - E(lo)
                p2 = E(hi) + E(lo) - 2*E(me)
                zb = Z[p][:3*n, :3*n] + Z[p][3*n:, 3*n:]/3
                M = M + w * (Ep.T @ zb @ Ep) + he(Ep.T @ N[p][:3*n] @ p1 + Ep.T @ N[p][3*n:] @ p2)
            if not aug:  # y1, y2 unused: pin them
                M = M - (E("y1").T @ E("y1") + E("y2").T @ E("y2"))
            cons.append(0.5*(M + M.T) << -eps*np.eye(k))
    pr = cp.Problem(cp.Minimize(0), cons)
    try:
        pr.solve(solver="CLARABEL")
    except cp.error.SolverError:
        return False
    return pr.status == "optimal"



def bisect(mu_lo, mu_hi, aug, lo=1.0, hi=8.0, tol=1e-3):
    """The largest h of the bisection found feasible (None: not feasible at ``lo``)."""
    if not feasible(lo, mu_lo, mu_hi, aug):
        return None
    while hi - lo > tol*lo:
        mid = 0.5*(lo+hi)
        lo, hi = (mid, hi) if feasible(mid, mu_lo, mu_hi, aug) else (lo, mid)
    return lo



if __name__ == "__main__":
    print("|ḣ| ≤ μ | free-matrix (solver feasibility, not verified) | with [x; ẋ] in the Q integrals (same) |")
    for mu in [float(x) for x in sys.argv[1].split(",")]:
        print(f"{mu:g} | {bisect(-mu, mu, False)} | {bisect(-mu, mu, True)}", flush=True)
