"""The command line: deposit, info, demo, and its errors."""
import json

import numpy as np
import pytest

from sdbd import Packing
from sdbd.cli import main


def test_deposit_writes_npz_and_summary(tmp_path, capsys):
    out = tmp_path / "bed.npz"
    rc = main(["deposit", "--shape", "rod:3", "--count", "50", "--base", "8", "8", "--seed", "3",
               "--out", str(out), "--quiet", "--json", "--export", str(tmp_path / "bed.csv")])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["bodies"] == 50 and s["spheres"] == 150
    assert s["counters"]["events"] > 0
    p = Packing.load(out)
    assert p.n_bodies == 50 and p.templates[0].name == "rod:3"
    assert (tmp_path / "bed.csv").read_text().startswith("body,template,x,y,z,radius")


def test_same_command_same_file(tmp_path):
    args = ["deposit", "--shape", "sphere@0.5", "--shape", "rod:2@0.5", "--count", "80", "--base", "6", "6",
            "--seed", "9", "--quiet"]
    main(args + ["--out", str(tmp_path / "a.npz")])
    main(args + ["--out", str(tmp_path / "b.npz")])
    a, b = Packing.load(tmp_path / "a.npz"), Packing.load(tmp_path / "b.npz")
    assert np.array_equal(a.sphere_centers, b.sphere_centers)
    assert set(a.body_template.tolist()) == {0, 1}


def test_box_container_and_info(tmp_path, capsys):
    out = tmp_path / "box.npz"
    assert main(["deposit", "--container", "box", "--count", "60", "--base", "5", "5", "--out", str(out),
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["periodic"] == [False, False] and info["walls"] == 5


@pytest.mark.parametrize("argv, message", [
    (["--shape", "rdo:3"], "unknown shape"),
    (["--container", "box", "--periodic", "xy"], "cannot be periodic"),
    (["--shape", "rod:30"], "wider than the periodic base"),
    (["--size", "uniform:0.1", "--size", "fixed"], "--size options"),
    (["--base", "nan", "4"], "not finite"),
])
def test_bad_input_is_named(tmp_path, capsys, argv, message):
    try:
        rc = main(["deposit", "--count", "5", "--base", "6", "6", "--out", str(tmp_path / "x.npz"), "--quiet"] + argv)
    except SystemExit as exc:  # argparse type errors
        rc = exc.code
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_demo_writes_report(tmp_path):
    assert main(["demo", "--out", str(tmp_path), "--count", "2500", "--quiet"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "bulk packing fraction" in report
    for name in ("bed.npz", "bed.vtu", "side_view.png", "phi_profile.png", "measurement.json"):
        assert (tmp_path / name).stat().st_size > 0


def test_the_sdbd_command_runs_main_then_freezes_the_collector(monkeypatch):
    import sdbd.cli as cli

    calls = []
    monkeypatch.setattr(cli, "main", lambda: calls.append("main") or 3)
    monkeypatch.setattr(cli.gc, "freeze", lambda: calls.append("freeze"))
    assert cli.console_main() == 3
    assert calls == ["main", "freeze"]


def test_the_installed_sdbd_command_is_console_main():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["sdbd"] == "sdbd.cli:console_main"
