"""Tests of sdbd.io: LAMMPS dump (read back by MDAnalysis), VTK (meshio) and CSV writers."""

from __future__ import annotations

import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sdbd import io as sio
from sdbd.io import write, write_csv, write_lammps_dump, write_vtk


def fake_packing(periodic=(True, True), seed=0):
    """Three bodies of two templates (a sphere and a dimer), one straddling x = Lx."""
    rng = np.random.default_rng(seed)
    centers = np.array(
        [
            [1.0, 1.0, 0.5],  # body 0: sphere (template 0)
            [2.3, 1.2, 0.5],  # body 1: dimer (template 1)
            [3.1, 1.2, 0.6],
            [3.9, 2.5, 1.4],  # body 2: dimer straddling x = 4
            [4.6, 2.5, 1.7],
        ]
    )
    centers[:, :2] += rng.uniform(-1e-3, 1e-3, size=(5, 2)) + 1.0 / 3.0
    return SimpleNamespace(
        sphere_centers=centers,
        sphere_radii=np.array([0.5, 0.45, 0.45, 0.45, 0.45]) + rng.uniform(0, 1e-3, 5),
        sphere_body=np.array([0, 1, 1, 2, 2]),
        body_template=np.array([0, 1, 1]),
        box=np.array([4.0, 3.5]),
        periodic=np.array(periodic, dtype=bool),
    )


# --------------------------------------------------------------------------------------------
# LAMMPS dump
# --------------------------------------------------------------------------------------------


def test_lammps_dump_text(tmp_path):
    p = fake_packing(periodic=(True, False))
    out = write_lammps_dump(p, tmp_path / "bed.dump")
    lines = out.read_text().splitlines()
    assert lines[0] == "ITEM: TIMESTEP" and lines[1] == "0"
    assert lines[2] == "ITEM: NUMBER OF ATOMS" and lines[3] == "5"
    assert lines[4] == "ITEM: BOX BOUNDS pp ff ff"
    assert [float(x) for x in lines[5].split()] == [0.0, 4.0]
    assert [float(x) for x in lines[6].split()] == [0.0, 3.5]
    zlo, zhi = (float(x) for x in lines[7].split())
    assert zlo == 0.0
    assert zhi == np.max(p.sphere_centers[:, 2] + p.sphere_radii)
    assert lines[8] == "ITEM: ATOMS id type mol x y z radius"
    rows = [l.split() for l in lines[9:]]
    assert len(rows) == 5
    np.testing.assert_array_equal([int(r[0]) for r in rows], [1, 2, 3, 4, 5])
    np.testing.assert_array_equal([int(r[1]) for r in rows], [1, 2, 2, 2, 2])
    np.testing.assert_array_equal([int(r[2]) for r in rows], [1, 2, 2, 3, 3])
    xyz = np.array([[float(v) for v in r[3:6]] for r in rows])
    np.testing.assert_array_equal(xyz, p.sphere_centers)  # exact: 17 digits
    np.testing.assert_array_equal([float(r[6]) for r in rows], p.sphere_radii)


@pytest.mark.parametrize("periodic,expected", [((True, True), "pp pp ff"), ((False, False), "ff ff ff")])
def test_lammps_boundary_flags(tmp_path, periodic, expected):
    out = write_lammps_dump(fake_packing(periodic), tmp_path / "a.lammpstrj", timestep=7)
    lines = out.read_text().splitlines()
    assert lines[1] == "7"
    assert lines[4] == f"ITEM: BOX BOUNDS {expected}"


def test_lammps_dump_read_by_mdanalysis(tmp_path):
    mda = pytest.importorskip("MDAnalysis")
    p = fake_packing()
    path = write_lammps_dump(p, tmp_path / "bed.dump")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Guessed all Masses to 1.0"
        u = mda.Universe(str(path), format="LAMMPSDUMP")
    assert len(u.atoms) == 5
    np.testing.assert_allclose(u.atoms.positions, p.sphere_centers, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(u.atoms.ids, [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(u.atoms.resids, p.sphere_body + 1)
    np.testing.assert_array_equal(u.atoms.types.astype(int), p.body_template[p.sphere_body] + 1)
    zhi = np.max(p.sphere_centers[:, 2] + p.sphere_radii)
    np.testing.assert_allclose(u.dimensions[:3], [4.0, 3.5, zhi], rtol=1e-6)
    # radii through the reader's additional columns
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u2 = mda.Universe(str(path), format="LAMMPSDUMP", additional_columns=["radius"])
    np.testing.assert_allclose(u2.trajectory.ts.data["radius"], p.sphere_radii, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# VTK
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".vtu", ".vtk"])
def test_vtk_round_trip(tmp_path, suffix):
    meshio = pytest.importorskip("meshio")
    p = fake_packing()
    path = write_vtk(p, tmp_path / f"bed{suffix}")
    mesh = meshio.read(path)
    np.testing.assert_allclose(mesh.points, p.sphere_centers, rtol=0, atol=1e-12)
    assert len(mesh.cells) == 1 and mesh.cells[0].type == "vertex"
    np.testing.assert_array_equal(mesh.cells[0].data.ravel(), np.arange(5))
    np.testing.assert_allclose(np.ravel(mesh.point_data["radius"]), p.sphere_radii, rtol=1e-15)
    np.testing.assert_array_equal(np.ravel(mesh.point_data["body"]), p.sphere_body)
    np.testing.assert_array_equal(np.ravel(mesh.point_data["template"]), [0, 1, 1, 1, 1])


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------


def test_csv_round_trip(tmp_path):
    p = fake_packing()
    path = write_csv(p, tmp_path / "bed.csv")
    text = path.read_text().splitlines()
    assert text[0] == "body,template,x,y,z,radius"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (5, 6)
    np.testing.assert_array_equal(data[:, 0], p.sphere_body)
    np.testing.assert_array_equal(data[:, 1], [0, 1, 1, 1, 1])
    np.testing.assert_array_equal(data[:, 2:5], p.sphere_centers)
    np.testing.assert_array_equal(data[:, 5], p.sphere_radii)


# --------------------------------------------------------------------------------------------
# dispatch and errors
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,first",
    [("a.dump", "ITEM: TIMESTEP"), ("a.LAMMPSTRJ", "ITEM: TIMESTEP"), ("a.csv", "body,template"),
     ("a.vtu", "<?xml"), ("a.vtk", "# vtk DataFile")],
)
def test_write_dispatch(tmp_path, name, first):
    out = write(fake_packing(), tmp_path / name)
    assert Path(out).name == name
    with open(out, "rb") as fh:
        head = fh.read(64).decode("latin-1")
    assert head.startswith(first)


@pytest.mark.parametrize("name", ["a.txt", "a", "a.dump.gz", "a.xyz"])
def test_write_unknown_suffix(tmp_path, name):
    with pytest.raises(ValueError, match="known suffixes: .dump, .lammpstrj, .vtu, .vtk, .csv"):
        write(fake_packing(), tmp_path / name)
    assert not (tmp_path / name).exists()


def test_exports():
    assert set(sio.__all__) >= {"write", "write_lammps_dump", "write_vtk", "write_csv"}


def test_bad_packings(tmp_path):
    with pytest.raises(TypeError, match="Packing-like"):
        write_csv(SimpleNamespace(sphere_centers=np.zeros((1, 3))), tmp_path / "x.csv")
    p = fake_packing()
    p.sphere_radii = p.sphere_radii[:3]
    with pytest.raises(ValueError, match="disagree"):
        write_lammps_dump(p, tmp_path / "x.dump")
    p = fake_packing()
    p.sphere_body = np.array([0, 1, 1, 2, 3])
    with pytest.raises(ValueError, match="body_template"):
        write_vtk(p, tmp_path / "x.vtu")


def test_empty_packing(tmp_path):
    p = SimpleNamespace(sphere_centers=np.zeros((0, 3)), sphere_radii=np.zeros(0),
                        sphere_body=np.zeros(0, dtype=np.int64), body_template=np.zeros(0, dtype=np.int64),
                        box=np.array([2.0, 2.0]), periodic=np.array([True, True]))
    lines = write_lammps_dump(p, tmp_path / "e.dump").read_text().splitlines()
    assert lines[3] == "0" and len(lines) == 9
    assert write_csv(p, tmp_path / "e.csv").read_text() == "body,template,x,y,z,radius\n"


def test_real_packing(tmp_path):
    """The writers take a real ``sdbd.Packing`` as well as a duck-typed one."""
    from sdbd.packing import Packing
    from sdbd.templates import rod, sphere

    f = fake_packing()
    pk = Packing(
        f.sphere_centers, f.sphere_radii, f.sphere_body, f.body_template,
        body_com=np.zeros((3, 3)), body_quat=np.tile([1.0, 0, 0, 0], (3, 1)),
        box=f.box, periodic=f.periodic, templates=[sphere(), rod(2)],
    )
    data = np.loadtxt(write(pk, tmp_path / "r.csv"), delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], f.sphere_body)
    np.testing.assert_array_equal(data[:, 1], f.body_template[f.sphere_body])
    np.testing.assert_array_equal(data[:, 2:5], f.sphere_centers)
    np.testing.assert_array_equal(data[:, 5], f.sphere_radii)
