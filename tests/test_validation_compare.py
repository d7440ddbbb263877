"""Comparison of measurements: differences, combined errors, tolerances, rendering."""

import math

import pytest

from validation import Measurement, Tolerance, compare


def _m(phi, phi_err, z, z_err):
    return Measurement({"phi_bulk": phi, "z_sphere": z, "n_bodies_bulk": 100},
                       {"phi_bulk": phi_err, "z_sphere": z_err}, {"margin": 3.0})


def test_differences_combined_errors_and_verdicts():
    ms = {"sdbd": _m(0.581, 0.0003, 6.0, 0.01), "dem": _m(0.585, 0.0004, 5.6, 0.03)}
    c = compare(ms, {"phi_bulk": 0.002, "z_sphere": Tolerance(rel=0.1)})
    phi = c.get("phi_bulk")
    assert phi.diff == pytest.approx(0.004)
    assert phi.se == pytest.approx(0.0005)
    assert phi.z == pytest.approx(8.0)
    assert phi.passed is False
    z = c.get("z_sphere")
    assert z.passed is True and z.allowed == pytest.approx(0.6)
    assert c.get("n_bodies_bulk").passed is None
    assert not c.passed and [r.metric for r in c.failures] == ["phi_bulk"]
    # with an allowance of 10 σ the φ difference passes
    c2 = compare(ms, {"phi_bulk": Tolerance(abs=0.002, sigma=10)})
    assert c2.passed


def test_three_beds_reference_and_rendering():
    ms = {"a": _m(0.58, 0.001, 6, 0.1), "b": _m(0.58, 0.001, 6, 0.1),
          "c": _m(0.60, float("nan"), 6, 0.1)}
    c = compare(ms, {"phi_bulk": 0.005}, reference="b")
    assert {r.other for r in c.rows} == {"a", "c"}
    row = c.get("phi_bulk", other="c")
    assert row.errors_known is False and row.passed is False
    txt = c.to_text()
    assert "FAIL" in txt and "phi_bulk" in txt
    md = c.to_markdown()
    assert md.startswith("| metric |") and "**overall: FAIL**" in md
    d = c.to_dict()
    assert d["passed"] is False and len(d["rows"]) == 6


def test_measurement_json_round_trip():
    m = _m(0.58, 0.001, 6.0, 0.1)
    back = Measurement.from_json(m.to_json())
    assert back.values["phi_bulk"] == 0.58 and back.error("z_sphere") == 0.1
    assert back.info["margin"] == 3.0
    assert math.isnan(back.error("n_bodies_bulk"))


def test_invalid_input():
    with pytest.raises(ValueError, match="at least two"):
        compare({"a": _m(0.5, 0, 6, 0)})
    with pytest.raises(ValueError, match="reference"):
        compare({"a": _m(0.5, 0, 6, 0), "b": _m(0.5, 0, 6, 0)}, reference="x")
    with pytest.raises(ValueError, match="not measured"):
        compare({"a": _m(0.5, 0, 6, 0), "b": _m(0.5, 0, 6, 0)}, {"psi": 1.0})
    with pytest.raises(ValueError, match="Tolerance.abs"):
        Tolerance(abs=-1)
