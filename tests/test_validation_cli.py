"""``python -m validation measure`` and the compare/report subcommands."""

import json
import subprocess
import sys
import types

import numpy as np
import pytest

from validation import Bed, measure
from validation.cli import main
from validation.testing import fcc_bed, jittered_fcc_bed

REQUIRED = {"phi_bulk", "phi_bulk_err", "z_sphere", "z_body", "n_bodies_bulk", "margin",
            "contact_tol"}


@pytest.fixture
def bed_file(tmp_path):
    p = tmp_path / "fcc.npz"
    fcc_bed((4, 4, 10)).to_npz(p)
    return p


def test_measure_prints_one_json_object(bed_file, capsys):
    assert main(["measure", str(bed_file), "--margin", "2", "--contact-tol", "1e-3"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert REQUIRED <= set(d)
    assert d["phi_bulk"] == pytest.approx(np.pi / np.sqrt(18), abs=0.01)
    assert d["z_sphere"] == 12 and d["z_body"] == 12
    assert d["margin"] == 2.0 and d["contact_tol"] == 1e-3
    assert isinstance(d["n_bodies_bulk"], int)


def test_measure_as_module_with_rdf(tmp_path):
    p = tmp_path / "j.npz"
    jittered_fcc_bed((6, 6, 12), spacing=1.0, jitter=0.003, seed=1).to_npz(p)
    out = subprocess.run([sys.executable, "-m", "validation", "measure", str(p), "--rdf",
                          "--contact-tol", "1e-2"], capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert REQUIRED <= set(d) and "rdf_g" in d and "rdf_peak_r" in d
    assert d["z_sphere"] == pytest.approx(12, abs=0.5)


def test_measure_error_is_reported(tmp_path, capsys):
    p = tmp_path / "small.npz"
    fcc_bed((3, 3, 2)).to_npz(p)
    assert main(["measure", str(p), "--margin", "5"]) == 2
    assert "leaves no bulk" in capsys.readouterr().err


def test_compare_subcommand(tmp_path, capsys, bed_file):
    j = tmp_path / "a.json"
    j.write_text(measure(Bed.from_npz(bed_file), margin=2).to_json())
    rc = main(["compare", f"ref={j}", f"same={bed_file}", "--margin", "2",
               "--tol", "phi_bulk=0.001"])
    assert rc == 0
    assert "overall: PASS" in capsys.readouterr().out


def test_report_hook_dispatches(monkeypatch):
    seen = {}
    fake = types.ModuleType("validation.report")
    fake.main = lambda argv: seen.setdefault("argv", argv) and 0
    monkeypatch.setitem(sys.modules, "validation.report", fake)
    assert main(["report", "--out", "x"]) == 0
    assert seen["argv"] == ["--out", "x"]
