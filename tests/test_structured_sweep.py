"""A synthesis sweep with ``[design] structure``: every certified column keeps the structure."""
from __future__ import annotations

import pytest

import jaxdelay as jd
from jaxdelay.sweep import load_result, run_sweep, spec_from_dict

MASK = {"kind": "masked", "free": [[True, False]]}  # paper:2: the input must not see the second output


def test_structure_in_a_spec_is_checked_against_the_controller():
    base = {"system": "paper:2", "grid": {"h_max": [0.3], "gamma": [3.0]}}
    with pytest.raises(jd.InputError) as e:
        spec_from_dict({**base, "design": {"structure": {"kind": "pi"}}}, "s.toml")
    assert e.value.field == "design.structure" and "nc = 2" in str(e.value)
    with pytest.raises(jd.InputError) as e:
        spec_from_dict({**base, "design": {"structure": {"kind": "masked", "free": [[1, 0, 1]]}}}, "s.toml")
    assert e.value.field == "design.structure"


def test_structured_sweep_keeps_the_structure(tmp_path):
    from jaxdelay.certificate import from_dict
    from jaxdelay.sweep._store import Store

    spec = spec_from_dict({"system": "paper:2", "grid": {"h_max": [0.3, 0.5], "gamma": [2.5, 50.0]},
                           "design": {"structure": MASK, "max_iter": 3, "starts": 1}}, "s.toml")
    run_sweep(spec, tmp_path / "out", workers=1, progress=False, plot=False)
    assert (load_result(tmp_path / "out").status == "certified").any()
    system = jd.load_system("paper:2")
    certs = [c["certificate"] for c in Store(tmp_path / "out", create=False).columns().values() if c["certificate"]]
    assert certs
    for data in certs:
        cert = from_dict(data, "column")
        assert cert.gain()[0, 1] == 0.0 and jd.verify(system, cert).certified
        assert data["structure"]["kind"] == "masked"   # a neighbour's controller analysed here keeps it too


def test_a_spec_names_a_built_in_example_and_its_structure():
    from pathlib import Path

    from jaxdelay.sweep import load_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "sweeps" / "pi_input_delay.toml")
    assert spec.system.n == 1 and spec.nc == 1
    assert spec.design_at(None)["structure"]["kind"] == "pi"
