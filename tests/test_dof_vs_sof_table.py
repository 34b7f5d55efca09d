"""The generated-plant table's arithmetic (benchmarks/dof_vs_sof.py): which rows count as strictly better, as
better with a dynamic controller, as worse; the designs themselves run in the benchmark (minutes each)."""
from benchmarks.dof_vs_sof import generated_cases, load, markdown, summary


def _r(plant, sof, dof, collapsed, better, never_worse=True, floor=1.0):
    return {"plant": plant, "n": 3, "vertices": 2, "p": 1, "nc": 1, "h_max": 0.8, "d": None, "sof_gamma": sof,
            "sof_started_gamma": dof, "dynamics_started_gamma": None, "dof_gamma": dof, "strictly_better": better,
            "never_worse": never_worse, "collapsed": collapsed, "norm_floor": floor, "wall_s": 1.0, "sdps": 3}


def test_summary_counts_and_table_cells():
    rows = [_r("gen:1", 2.0, 1.5, False, True), _r("gen:1", 2.0, 1.99, True, True), _r("gen:2", 2.0, 2.0, True, False),
            _r("gen:3", None, 3.0, False, True), _r("gen:4", 1.0, 1.2, False, False, never_worse=False, floor=0.6)]
    line = summary(rows)
    assert line.startswith("5 designs on 4 plants: DOF strictly better than SOF in 3 designs (on 2 of 4 plants), 2 of")
    assert "(on 2 plants;" in line and line.endswith("worse in 1")
    table = markdown(rows).splitlines()
    assert "| 2.50e-01 | no |" in table[2] and "| DOF only | no |" in table[5] and "| -2.00e-01 | no |" in table[6]
    assert "| 0.6 | 2 |" in table[6]                      # floor, DOF γ / floor = 1.2 / 0.6


def test_the_generated_set_has_every_shape_the_issue_asks_for():
    import numpy as np

    shapes = {(s.n, s.n_vertices, s.p) for s in map(load, generated_cases())}
    assert max(n for n, _, _ in shapes) == 6 and {v for _, v, _ in shapes} == {1, 2, 3}
    assert all(p < n for n, _, p in shapes)
    for name in generated_cases():
        s = load(name)
        assert all(np.linalg.eigvals(A).real.max() > 0.05 for A in np.asarray(s.A)), name   # every vertex open-loop unstable
