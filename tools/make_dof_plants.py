"""Generate the plants of the DOF-against-SOF table (issue 29): ``benchmarks/dof_plants/gen{1..6}.toml`` and
``cases.toml``.

Shapes the own set (tools/make_own_plants.py) lacks: n = 2–6 states, 1–3 vertices, one input, p < n
measured outputs (partial measurement), every vertex open-loop unstable. The own generator's 6-state
draw never passed: two unstable modes, one input and a random static gain set stabilise no draw. Here
a draw is made stabilisable instead of hoped to be: a gain F₀ is drawn with the plant and the nominal
A = A_cl − B_u F₀ C_y, with A_cl Hurwitz (eigenvalues −0.5…−3), so u = F₀ y stabilises the nominal loop
at zero delay while A itself is unstable. A draw is kept when

1. every vertex's A (the nominal one perturbed, 10 %) has an eigenvalue with real part > 0.05,
2. a gain of the set {s·F₀} ∪ (random gains) stabilises every frozen loop (vertices, edge midpoints) at
   every constant delay up to h_stab = max over that set of the smallest delay margin (capped at H_CAP), and
3. at h_max = 0.4·h_stab (2 digits) a fixed-gain analysis (Corollary 1, or Theorem 1 with d = 0.3 for
   the plant marked so) certifies one of the 12 best screened gains: the SOF design has a start.

Run from the repository root (deterministic: seed 2929, rejection sampling in a fixed order)::

    python tools/make_dof_plants.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_own_plants import accept, cases_toml  # noqa: E402

SEED = 2929
SHAPES = [(2, 1, 1, None), (3, 2, 1, 0.3), (4, 3, 2, None), (5, 1, 2, None), (6, 2, 2, None),
          (6, 3, 3, None)]  # (n, vertices, p, d)
H_CAP = 2.0  # a delay margin above this counts as H_CAP: h_max stays where the designs have to work
OUT = Path(__file__).resolve().parents[1] / "benchmarks" / "dof_plants"


def draw(rng, n, nv, p):
    """One candidate (common matrices, vertices, F₀): A = A_cl − B_u F₀ C_y perturbed per vertex, small A_h,
    z = (x₁, u)."""
    lam = -0.5 - 2.5 * rng.random(n)
    V = rng.standard_normal((n, n)) + 2 * np.eye(n)
    Acl = V @ np.diag(lam) @ np.linalg.inv(V)
    Bu, Cy = rng.standard_normal((n, 1)), rng.standard_normal((p, n))
    F0 = (1.0 + 4.0 * rng.random()) * rng.standard_normal((1, p)) / np.sqrt(p)
    A0 = Acl - Bu @ F0 @ Cy
    verts = []
    for _ in range(nv):
        A = A0 + 0.1 * np.linalg.norm(A0, 2) * rng.standard_normal((n, n)) / np.sqrt(n)
        verts.append({"A": A, "Ah": 0.2 * rng.standard_normal((n, n)) / np.sqrt(n)})
    common = {"Bu": Bu, "Bw": rng.standard_normal((n, 1)), "Cy": Cy, "Dyw": np.zeros((p, 1)),
              "Cz": np.vstack([np.eye(n)[:1], np.zeros((1, n))]), "Du": np.array([[0.0], [1.0]]),
              "Dzw": np.zeros((2, 1))}
    return common, verts, F0


def gain_set(F0, p, rng):
    """The planted gain scaled (0.3…3, 24 steps) and 200 random directions × magnitudes 10⁻²…10²."""
    planted = np.logspace(np.log10(0.3), np.log10(3.0), 24)[:, None, None] * F0[None]
    g = rng.standard_normal((200, 1, p))
    g = g / np.linalg.norm(g, axis=-1, keepdims=True) * np.logspace(-2, 2, 200)[rng.permutation(200)][:, None, None]
    return np.concatenate([planted, g])


def main():
    import jax
    jax.config.update("jax_enable_x64", True)

    rng = np.random.default_rng(SEED)
    OUT.mkdir(parents=True, exist_ok=True)
    cases = []
    for k, (n, nv, p, d) in enumerate(SHAPES, start=1):
        for attempt in range(100):
            common, verts, F0 = draw(rng, n, nv, p)
            gains = gain_set(F0, p, np.random.default_rng(SEED + 100 * k + attempt))
            desc = (f"DOF-vs-SOF plant {k} (tools/make_dof_plants.py, seed {SEED}, draw {attempt}): n = {n}, "
                    f"{nv} open-loop unstable vert{'ices' if nv > 1 else 'ex'}, one input, {p} of {n} states' "
                    f"combinations measured")
            kept = accept(f"gen:{k}", desc, common, verts, gains, d, H_CAP, f"gen:{k} draw {attempt}")
            if kept is None:
                continue
            text, hs, h, F = kept
            (OUT / f"gen{k}.toml").write_text(text)
            cases.append((k, h, d, hs))
            print(f"gen:{k}: n={n} vertices={nv} p={p} draw {attempt}: h_stab ≈ {hs:.3g}, h_max {h}, d {d}, "
                  f"certified F = {np.ravel(F)}", file=sys.stderr)
            break
        else:
            print(f"no plant found for shape {(n, nv, p, d)}; skipped", file=sys.stderr)
    (OUT / "cases.toml").write_text(cases_toml("# h_max / d of each DOF-vs-SOF plant (written by tools/make_dof_plants.py)",
                                               "gen", cases, H_CAP))


if __name__ == "__main__":
    main()
