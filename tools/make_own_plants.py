"""Generate the "own plants" benchmark set (issue 12): ``jaxdelay/data/own/plant{1..5}.toml`` and ``cases.toml``.

Plants nobody tuned the defaults on: n = 3–6 states, 2–4 vertices (A and A_h vary), one input, one
measured output (two of six for the 6-state plant: partial measurement), every vertex open-loop
unstable. A draw is kept only when

1. every vertex's A is unstable (some eigenvalue with real part > 0.05; A = V Λ V⁻¹ with one or
   two unstable modes, perturbed per vertex),
2. some gain F of a fixed random set stabilises every frozen loop (vertices, edge midpoints) at
   every constant delay up to h_stab = max_F min_loops delay_margin (exact crossing delays,
   :func:`jaxdelay.delay_margin`; capped at H_CAP), and
3. at h_max = 0.4·h_stab (rounded to 2 digits) a fixed-gain analysis (Corollary 1, or Theorem 1
   with d = 0.3 for the plants marked so) certifies one of the 12 best screened gains.

Run from the repository root (deterministic: seed 2024, rejection sampling in a fixed order)::

    python tools/make_own_plants.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

SEED = 2024
SHAPES = [(3, 2, None, 1), (3, 3, 0.3, 1), (4, 2, None, 1), (5, 2, 0.3, 1), (6, 3, None, 2)]  # (n, vertices, d, p)
H_CAP = 10.0  # a loop stable for every delay has h_stab = H_CAP
OUT = Path(__file__).resolve().parents[1] / "jaxdelay" / "data" / "own"


def draw(rng, n, nv, p=1):
    """One candidate: A = V Λ V⁻¹ with one or two unstable modes (+0.2…0.8) and the others at −0.5…−3,
    perturbed per vertex (10 %), small A_h; z = (x₁, u)."""
    n_uns = 1 if n < 5 else 2
    lam = np.concatenate([0.2 + 0.6 * rng.random(n_uns), -0.5 - 2.5 * rng.random(n - n_uns)])
    V = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A0 = V @ np.diag(lam) @ np.linalg.inv(V)
    verts = []
    for _ in range(nv):
        A = A0 + 0.1 * np.linalg.norm(A0, 2) * rng.standard_normal((n, n)) / np.sqrt(n)
        verts.append({"A": A, "Ah": 0.2 * rng.standard_normal((n, n)) / np.sqrt(n)})
    common = {"Bu": rng.standard_normal((n, 1)), "Bw": rng.standard_normal((n, 1)),
              "Cy": rng.standard_normal((p, n)), "Dyw": np.zeros((p, 1)),
              "Cz": np.vstack([np.eye(n)[:1], np.zeros((1, n))]), "Du": np.array([[0.0], [1.0]]),
              "Dzw": np.zeros((2, 1))}
    return common, verts


def to_toml(name, desc, common, verts):
    mat = lambda M: "[" + ", ".join("[" + ", ".join(f"{x:.6g}" for x in row) + "]" for row in np.atleast_2d(M)) + "]"
    lines = [f'name = "{name}"', f'description = "{desc}"']
    lines += [f"{k:<3} = {mat(v)}" for k, v in common.items()]
    for v in verts:
        lines += ["", "[[vertices]]"] + [f"{k:<3} = {mat(M)}" for k, M in v.items()]
    return "\n".join(lines) + "\n"


def margins(system, gains):
    """Delay margin of each gain: the smallest over the frozen loops (vertices, edge midpoints)."""
    from jaxdelay.batched import screen
    r = screen(system, gains, 1.0, n_samples=0, n_edge=1, hinf=False)
    return np.asarray(r.margin).min(axis=-1)


def h_stab(system, gains, cap=H_CAP):
    """The largest delay margin of the gain set (each the smallest over the frozen loops), capped at ``cap``."""
    return float(min(np.nan_to_num(margins(system, gains), nan=0.0).max(), cap))


def cases_toml(header, prefix, cases, cap):
    """The ``cases.toml`` text: one table ``[{prefix}{k}]`` with h_max, h_stab (and d) per case (k, h, d, hs, ...)."""
    rows = [header]
    for k, h, d, hs, *_ in cases:
        rows += ["", f"[{prefix}{k}]", f"h_max = {h}",
                 f"h_stab = {hs:.4g}  # largest delay margin of the generator's gain set (min over frozen loops; cap {cap:g})"]
        if d is not None:
            rows.append(f"d = {d}")
    return "\n".join(rows) + "\n"


def accept(name, desc, common, verts, gains, d, cap, label):
    """A draw through conditions 1–3 of the module docstring (shared with tools/make_dof_plants.py): every vertex
    unstable, h_stab (capped at ``cap``) ≥ 0.05 from ``gains``, a certified gain at h_max = 0.4·h_stab (2 digits).
    Returns (TOML text, h_stab, h_max, F), or None where the draw is rejected; ``label`` starts the progress line."""
    from jaxdelay._system import from_dict
    import tomllib

    if any(np.linalg.eigvals(v["A"]).real.max() <= 0.05 for v in verts):
        return None
    text = to_toml(name, desc, common, verts)
    system = from_dict(tomllib.loads(text), source=name)
    hs = h_stab(system, gains, cap)
    print(f"  {label}: h_stab ≈ {hs:.3g}", file=sys.stderr, flush=True)
    if hs < 0.05:
        return None
    h = float(f"{0.4 * hs:.2g}")
    F = certify(system, h, d, gains)
    return None if F is None else (text, hs, h, F)


def gain_set(p, rng):
    """Scalar gains on a log grid of both signs (p = 1), else 400 random directions × magnitudes."""
    if p == 1:
        return np.concatenate([-np.logspace(-2, 2.5, 48), np.logspace(-2, 2.5, 48)]).reshape(-1, 1, 1)
    g = rng.standard_normal((400, 1, p))
    return g / np.linalg.norm(g, axis=-1, keepdims=True) * np.logspace(-2, 2.5, 400)[rng.permutation(400)][:, None, None]


def certify(system, h, d, gains):
    from jaxdelay.batched import screen
    from jaxdelay.lmi.analysis import analyze
    r = screen(system, gains, h, n_delays=9, n_samples=4, n_edge=1, hinf=True)
    g = np.where(np.asarray(r.stable), np.asarray(r.gamma_lower), np.inf)
    for i in np.argsort(g)[:12]:
        if np.isfinite(g[i]) and analyze(system, gains[i], h, d).certified:
            return gains[i]
    return None


def main():
    import jax
    jax.config.update("jax_enable_x64", True)

    rng = np.random.default_rng(SEED)
    OUT.mkdir(parents=True, exist_ok=True)
    cases = []
    for k, (n, nv, d, p) in enumerate(SHAPES, start=1):
        gains = gain_set(p, np.random.default_rng(SEED + k))
        for attempt in range(200):
            common, verts = draw(rng, n, nv, p)
            desc = (f"own plant {k} (tools/make_own_plants.py, seed {SEED}, draw {attempt}): n = {n}, "
                    f"{nv} open-loop unstable vertices, one input, {p} measured output{'s' if p > 1 else ''}")
            kept = accept(f"own:{k}", desc, common, verts, gains, d, H_CAP, f"draw {attempt}")
            if kept is None:
                continue
            text, hs, h, F = kept
            (OUT / f"plant{k}.toml").write_text(text)
            cases.append((k, h, d, hs, F))
            print(f"own:{k}: n={n} vertices={nv} p={p} draw {attempt}: h_stab ≈ {hs:.3g}, h_max {h}, d {d}, certified F = {np.ravel(F)}",
                  file=sys.stderr)
            break
        else:
            print(f"no plant found for shape {(n, nv, d)}; skipped", file=sys.stderr)
    (OUT / "cases.toml").write_text(cases_toml("# h_max / d of each own plant's benchmark design (written by "
                                               "tools/make_own_plants.py)", "own", cases, H_CAP))


if __name__ == "__main__":
    main()
