"""Bad input is refused with one clear line before any work; files are written atomically."""

from __future__ import annotations

import importlib
import json
import os
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import sdbd
from sdbd import Packing, Scene, Template, Wall, parse_shape
from sdbd.cli import main
from sdbd.io import write, write_csv
from sdbd.io.atomic import atomic_open
from sdbd.templates import _extent, _pair_extent, _support_spheres, cube

ROOT = Path(__file__).resolve().parents[1]
# the module (``sdbd.deposit`` the attribute is the function)
sdbd_deposit = importlib.import_module("sdbd.deposit")


def _cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line_error(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _no_deposit(monkeypatch):
    """Make any deposition fail loudly: the checks under test must come before it."""
    def boom(*a, **k):
        raise AssertionError("the deposition ran before the input was checked")

    monkeypatch.setattr(sdbd_deposit, "deposit", boom)


def small_packing(n=3) -> Packing:
    """A hand-made packing of ``n`` unit spheres in a row (no deposition)."""
    c = np.column_stack([np.arange(n) + 0.5, np.full(n, 0.5), np.full(n, 0.5)])
    return Packing(c, np.full(n, 0.5), np.arange(n), np.zeros(n, int), c, np.tile([1.0, 0, 0, 0], (n, 1)),
                   (float(n), 1.0), (True, True), [parse_shape("sphere")], meta={"note": "hand made"})


# ------------------------------------------------------------------ silently wrong beds
@pytest.mark.parametrize("normal, periodic, axis", [
    ((1.0, 0.0, 0.0), (True, True), "x"),
    ((0.0, -1.0, 0.0), (False, True), "y"),
    ((-0.6, 0.0, 0.8), (True, False), "x"),  # an incline across x
])
def test_wall_across_a_periodic_axis_is_refused(normal, periodic, axis):
    with pytest.raises(ValueError, match=f"crosses the periodic axis {axis}"):
        Scene(parse_shape("sphere"), 10, (6, 6), periodic=periodic, walls=[Wall(normal, 0.0)])


def test_wall_along_a_periodic_axis_is_fine():
    sc = Scene(parse_shape("sphere"), 10, (6, 6), periodic=(False, True), walls=[Wall((1.0, 0, 0), 0.0)])
    assert sc.periodic == (False, True)


def test_cli_wall_on_periodic_base(capsys, tmp_path, monkeypatch):
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--count", "400", "--base", "6", "6", "--wall", "1", "0", "0", "0",
                      "--out", str(tmp_path / "w.npz"))
    assert rc == 2 and "periodic axis x" in _one_line_error(err)
    assert not (tmp_path / "w.npz").exists()


@pytest.mark.parametrize("centers, radii, msg", [
    ([[0, 0, 0], [1, 0, 0], [0, 0, 0]], [0.5, 0.5, 0.5], "sphere 2 inside sphere 0"),     # duplicate
    ([[0, 0, 0], [0.1, 0, 0]], [0.2, 0.5], "sphere 0 inside sphere 1"),                   # contained
    ([[0, 0, 0], [0.3, 0, 0]], [0.2, 0.5], "sphere 0 inside sphere 1"),                   # touching inside
])
def test_duplicated_or_contained_spheres_are_refused(centers, radii, msg):
    with pytest.raises(ValueError, match=msg):
        Template(centers, radii)


def test_overlapping_but_not_contained_spheres_are_fine():
    t = Template([[0, 0, 0], [0.31, 0, 0]], [0.2, 0.5])  # sticks out by 0.01
    assert t.n_spheres == 2


def test_csv_duplicate_rows_named_by_line(tmp_path):
    p = tmp_path / "dup.csv"
    p.write_text("x,y,z,r\n0,0,0,0.5\n1,0,0,0.5\n\n0,0,0,0.5\n")
    with pytest.raises(ValueError, match=r"dup.csv: 1 duplicated .*line 5 inside line 2"):
        Template.from_csv(p)


@pytest.mark.parametrize("text, msg", [
    ("0,0,0,0.5\n1,0,0,0.5,7\n", "line 2 .* has 5 fields, expected four numbers"),
    ("x,y,z,r\n0,0,0,0.5\n1,0,0\n", "line 3 .* has 3 fields, expected four numbers"),
    ("x,y,z,r,label\n0,0,0,0.5,a\n1,0,0,0.5\n", "line 3 .* has 4 fields, expected 5 fields"),
])
def test_csv_rows_of_the_wrong_width_are_refused(tmp_path, text, msg):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=msg):
        Template.from_csv(p)


def test_csv_named_extra_column_is_read(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("label,x,y,z,r\na,0,0,0,0.5\nb,1,0,0,0.5\n")
    assert Template.from_csv(p).n_spheres == 2


# ------------------------------------------------------------------ atomic writes
def _tmp_files(d: Path):
    return sorted(x.name for x in d.iterdir() if ".tmp" in x.name or x.name.startswith("."))


def test_save_interrupted_mid_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "bed.npz"
    small_packing(3).save(p)
    before = p.read_bytes()
    real = np.savez

    def dies_half_way(fh, **arrays):
        keys = list(arrays)
        real(fh, **{k: arrays[k] for k in keys[: len(keys) // 2]})
        raise KeyboardInterrupt  # as a SIGINT during the save

    monkeypatch.setattr(np, "savez", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        small_packing(5).save(p)
    assert p.read_bytes() == before and _tmp_files(tmp_path) == []
    assert sdbd.load(p).n_bodies == 3


class _RadiiFailLate(np.ndarray):
    """Radii whose list conversion fails: the writers meet it after writing their header."""

    def tolist(self):
        raise OSError(28, "No space left on device")


@pytest.mark.parametrize("suffix", [".csv", ".dump", ".vtu"])
def test_export_failing_mid_write_keeps_the_old_file(tmp_path, monkeypatch, suffix):
    p = tmp_path / f"bed{suffix}"
    write(small_packing(3), p)
    before = p.read_bytes()
    if suffix == ".vtu":
        import meshio

        def write_fails(self, path, *a, **k):
            Path(path).write_bytes(b"partial")
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(meshio.Mesh, "write", write_fails)
    else:
        import sdbd.io.csv
        import sdbd.io.lammps

        real = sdbd.io.lammps._packing_arrays

        def late_failure(packing):
            a = real(packing)
            a["radii"] = a["radii"].view(_RadiiFailLate)
            return a

        for mod in (sdbd.io.csv, sdbd.io.lammps):
            monkeypatch.setattr(mod, "_packing_arrays", late_failure)
    with pytest.raises(OSError, match="No space"):
        write(small_packing(4), p)
    assert p.read_bytes() == before and _tmp_files(tmp_path) == []


def test_atomic_file_gets_the_mode_of_a_plain_open(tmp_path):
    with atomic_open(tmp_path / "a.txt") as fh:
        fh.write("x")
    with open(tmp_path / "b.txt", "w") as fh:
        fh.write("x")
    mode = lambda p: stat.S_IMODE(os.stat(p).st_mode)  # noqa: E731
    assert mode(tmp_path / "a.txt") == mode(tmp_path / "b.txt")


def test_npz_uncompressed_by_default_compressed_on_request(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    pk = small_packing(50)
    pk.save(a)
    pk.save(b, compress=True)
    with zipfile.ZipFile(a) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}
    with zipfile.ZipFile(b) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    for p in (a, b):
        q = sdbd.load(p)
        np.testing.assert_array_equal(q.sphere_centers, pk.sphere_centers)
        assert q.meta == pk.meta


# ------------------------------------------------------------------ checks that can fail
def _measurement(phi, err):
    return {"phi_bulk": phi, "phi_bulk_err": err, "z_sphere": 6.0, "z_sphere_err": 0.01, "n_bodies_bulk": 100,
            "margin": 3.0}


def _vcli(*argv):
    r = subprocess.run([sys.executable, "-m", "validation", *argv], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    return r.returncode, r.stdout, r.stderr


def test_compare_without_tol_judges_within_three_sigma(tmp_path):
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text(json.dumps(_measurement(0.580, 0.001)))
    b.write_text(json.dumps(_measurement(0.580 + 39 * 0.001 * 2**0.5, 0.001)))  # 39 σ away
    c.write_text(json.dumps(_measurement(0.582, 0.001)))  # 1.4 σ away
    rc, out, _ = _vcli("compare", str(a), str(b))
    assert rc == 1 and "overall: FAIL" in out and "3σ" in out
    assert "judged: phi_bulk, z_sphere" in out and "not judged" in out and "n_bodies_bulk" in out
    rc, out, _ = _vcli("compare", str(a), str(c))
    assert rc == 0 and "overall: PASS" in out
    rc, out, _ = _vcli("compare", "--sigma", "1", str(a), str(c))
    assert rc == 1


def test_nothing_judged_is_not_a_pass():
    from validation import Measurement, compare

    m = Measurement({"n_bodies_bulk": 100}, {}, {})
    c = compare({"a": m, "b": m})
    assert c.passed is False and c.verdict().startswith("FAIL: no metric was judged")


@pytest.mark.parametrize("text, msg", [("", "not valid JSON"), ("{}", "no metrics"), ("[1, 2]", "JSON object")])
def test_compare_refuses_an_empty_or_invalid_json(tmp_path, text, msg):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(_measurement(0.58, 0.001)))
    b.write_text(text)
    rc, out, err = _vcli("compare", str(a), str(b))
    assert rc == 2 and "PASS" not in out
    line = _one_line_error(err)
    assert "b.json" in line and msg in line


# ------------------------------------------------------------------ memory before allocation
def test_memory_estimate_refuses_big_scenes_with_the_numbers():
    with pytest.raises(MemoryError, match=r"needs about 128 GB .* more than the memory limit 1 GB \(given\)"):
        Scene(parse_shape("sphere"), 10**9, (20, 20)).check_memory(1e9)
    with pytest.raises(MemoryError, match=r"search grid of 6,300,000,000 cells"):
        Scene(parse_shape("sphere"), 50, (30000, 30000)).check_memory(1e9)


def test_deposit_checks_memory_before_allocating(monkeypatch):
    class NoState:
        def __init__(self, *a, **k):
            raise AssertionError("buffers allocated before the memory check")

    monkeypatch.setattr(sdbd_deposit, "_State", NoState)
    with pytest.raises(MemoryError, match="memory limit"):
        sdbd.deposit(Scene(parse_shape("sphere"), 100, (20, 20)), memory_limit=1000)
    monkeypatch.setenv("SDBD_MEMORY_LIMIT", "1K")
    with pytest.raises(MemoryError, match=r"SDBD_MEMORY_LIMIT"):
        sdbd.deposit(Scene(parse_shape("sphere"), 100, (20, 20)))


@pytest.mark.parametrize("spec, count, base", [("sphere", 3000, (15, 15)), ("rod:3", 300, (12, 12)),
                                              ("sphere", 20, (80, 80))])
def test_memory_estimate_bounds_the_engine_buffers(spec, count, base):
    sc = Scene(parse_shape(spec), count, base, seed=1)
    est = sc.memory_estimate()["bytes"]
    engine = sdbd.deposit(sc).meta["engine_bytes"]
    # the estimate covers the engine's buffers and the Packing made from them
    assert engine <= est <= 4 * engine


@pytest.mark.parametrize("argv", [["--count", "1000000000"], ["--count", "50", "--base", "30000", "30000"],
                                  ["--count", "5", "--diameter", "1e-30"],
                                  ["--count", "100", "--memory-limit", "10K"]])
def test_cli_refuses_scenes_beyond_memory(capsys, tmp_path, monkeypatch, argv):
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", *argv, "--out", str(tmp_path / "m.npz"))
    line = _one_line_error(err)
    assert rc == 2 and "MemoryError" in line and "more than the memory limit" in line


# ------------------------------------------------------------------ work before checks
def _hull_extent(c, r):
    idx = _support_spheres(c, r)
    return _pair_extent(c[idx], r[idx])


@pytest.mark.parametrize("spec", ["cube:12", "rod:7", "agglomerate:30:2", "spiky:6", "tetrapod:3"])
def test_hull_extent_equals_the_pair_extent(spec):
    t = parse_shape(spec)
    assert _hull_extent(t.centers, t.radii) == _pair_extent(t.centers, t.radii)
    assert t.extent == pytest.approx(_pair_extent(t.centers, t.radii), rel=1e-14)


@pytest.mark.parametrize("seed", range(6))
def test_hull_extent_on_large_random_and_degenerate_bodies(seed):
    rng = np.random.default_rng(seed)
    m = 400
    c = rng.normal(size=(m, 3)) * [3.0, 1.0, 0.5]
    r = rng.uniform(0.2, 1.0, m) if seed % 2 else np.full(m, 0.5)
    if seed % 3 == 1:
        c[:, 2] = 0.0  # coplanar
    if seed % 3 == 2:
        c[:, 1:] = 0.0  # collinear
    assert len(_support_spheres(c, r)) < m
    assert _hull_extent(c, r) == _pair_extent(c, r)
    assert _extent(c, r) == _pair_extent(c, r)


def test_hull_extent_counts_the_radii():
    # two big spheres whose centres lie inside the hull of the small ones' centres realise the
    # extent (|c_i - c_j| + a_i + a_j = 5 + 8): the hull must be that of (c, a), not of c
    rng = np.random.default_rng(0)
    u = rng.normal(size=(400, 3))
    c = np.vstack([5.0 * u / np.linalg.norm(u, axis=1, keepdims=True), [[2.5, 0, 0], [-2.5, 0, 0]]])
    r = np.concatenate([np.full(400, 0.1), [4.0, 4.0]])
    assert _pair_extent(c, r) == pytest.approx(13.0)
    assert _extent(c, r) == _pair_extent(c, r)


def test_cube_100_refused_before_its_mass_properties(capsys, tmp_path, monkeypatch):
    import sdbd.templates as templates

    def no_mass_properties(*a, **k):
        raise AssertionError("mass properties computed before the fit check")

    monkeypatch.setattr(templates, "_union_mass_properties", no_mass_properties)
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--shape", "cube:100", "--base", "6", "6", "--count", "5",
                      "--out", str(tmp_path / "c.npz"))
    assert rc == 2 and "wider than the periodic base" in _one_line_error(err)
    assert cube(100).mass_properties_known is False


def test_large_template_shows_a_progress_line(capsys, tmp_path, monkeypatch):
    def stop(*a, **k):
        raise sdbd.DepositionError("stopped by the test")

    monkeypatch.setattr(sdbd_deposit, "deposit", stop)
    rc, _, err = _cli(capsys, "deposit", "--shape", "cube:14", "--base", "40", "40", "--count", "5",
                      "--out", str(tmp_path / "c.npz"))
    assert rc == 1 and "template cube:14: mass properties of 1,016 spheres ..." in err


@pytest.mark.parametrize("extra, msg", [
    (["--export", "bed.xyz"], "cannot tell the output format"),
    (["--export", "bed.csv", "--export", "bed.csv"], "given twice"),
    (["--export", "nofolder_is_a_file/x.csv"], "nofolder_is_a_file"),
])
def test_outputs_checked_before_the_deposition(capsys, tmp_path, monkeypatch, extra, msg):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "nofolder_is_a_file").write_text("")
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--count", "5", "--out", "bed.npz", *extra)
    assert rc == 2 and msg in _one_line_error(err)


def test_unwritable_out_reported_before_the_deposition(capsys, tmp_path, monkeypatch):
    (tmp_path / "f").write_text("")
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--count", "5", "--out", str(tmp_path / "f" / "bed.npz"))
    assert rc == 2 and str(tmp_path / "f") in _one_line_error(err)


# ------------------------------------------------------------------ raw tracebacks
def _broken_files(tmp_path):
    good = tmp_path / "good.npz"
    small_packing(20).save(good)
    data = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    nokey = tmp_path / "nokey.npz"
    np.savez(nokey, sphere_centers=np.zeros((2, 3)))
    return [trunc, empty, nokey]


def test_info_on_broken_files_one_line(capsys, tmp_path):
    for f in _broken_files(tmp_path):
        rc, _, err = _cli(capsys, "info", str(f))
        line = _one_line_error(err)
        assert rc == 2 and f.name in line, line


def test_measure_on_broken_files_one_line(tmp_path):
    for f in _broken_files(tmp_path):
        rc, _, err = _vcli("measure", str(f))
        line = _one_line_error(err)
        assert rc == 2 and f.name in line, line


def test_info_into_a_closed_pipe(tmp_path):
    p = tmp_path / "good.npz"
    small_packing(20).save(p)
    proc = subprocess.Popen([sys.executable, "-m", "sdbd.cli", "info", str(p)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    proc.stdout.close()  # the reader is gone before the first line is written (as with `| head`)
    err = proc.stderr.read().decode()
    assert proc.wait() == 1 and err == ""


# ------------------------------------------------------------------ smaller
@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_timeout_must_be_positive(capsys, value):
    with pytest.raises(SystemExit) as e:
        main(["deposit", "--count", "5", "--out", "x.npz", "--engine", "liggghts", "--timeout", value])
    assert e.value.code == 2 and "--timeout" in capsys.readouterr().err


@pytest.mark.parametrize("value", [0, -1.0, float("nan")])
def test_dem_run_refuses_a_timeout_that_is_not_positive(tmp_path, value):
    from plugins.base import check_timeout
    from plugins.runner import run_program

    with pytest.raises(ValueError, match="timeout must be"):
        check_timeout(value)
    with pytest.raises(ValueError, match="timeout must be"):
        run_program(["true"], tmp_path, tmp_path / "log", timeout=value)
    assert check_timeout(None) is None and check_timeout(2) == 2.0


def test_box_barely_wider_than_the_sphere(capsys, tmp_path, monkeypatch):
    # a unit sphere fits in a 1.001 box, but random drops would miss: said so, up front
    with pytest.raises(ValueError, match=r"fits in a 1.001 x 1.001 box, but only a fraction 1e-06"):
        Scene.walled_box(parse_shape("sphere"), 1, (1.001, 1.001))
    with pytest.raises(ValueError, match="does not fit in a 0.99 x 2 box"):
        Scene.walled_box(parse_shape("sphere"), 1, (0.99, 2.0))
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--count", "1", "--container", "box", "--base", "1.001", "1.001",
                      "--out", str(tmp_path / "b.npz"))
    assert rc == 2 and "fits in a 1.001 x 1.001 box" in _one_line_error(err)


def test_box_that_random_drops_fill():
    p = sdbd.deposit(Scene.walled_box(parse_shape("sphere"), 3, (1.05, 1.05), seed=2))
    assert p.n_bodies == 3


@pytest.mark.parametrize("shapes, msg", [
    (["sphere@0.5", "rod:2@0.4"], "sum to 0.9, not 1"),
    (["sphere@0.5", "rod:2"], "for every --shape or for none"),
    (["sphere@x"], "bad fraction"),
])
def test_mixture_fractions_not_normalised(capsys, tmp_path, monkeypatch, shapes, msg):
    _no_deposit(monkeypatch)
    argv = [a for s in shapes for a in ("--shape", s)]
    rc, _, err = _cli(capsys, "deposit", "--count", "5", *argv, "--out", str(tmp_path / "m.npz"))
    assert rc == 2 and msg in _one_line_error(err)


def test_mixture_without_fractions_is_equal_parts():
    from sdbd.cli import build_parser, scene_from_args

    args = build_parser().parse_args(["deposit", "--count", "5", "--shape", "sphere", "--shape", "rod:2",
                                      "--shape", "rod:3", "--out", "x.npz"])
    np.testing.assert_allclose(scene_from_args(args).fractions, [1 / 3] * 3)
    args = build_parser().parse_args(["deposit", "--count", "5", "--shape", "sphere@0.25", "--shape", "rod:2@0.75",
                                      "--out", "x.npz"])
    assert scene_from_args(args).fractions.tolist() == [0.25, 0.75]


def test_existing_outputs_need_force(capsys, tmp_path, monkeypatch):
    out, exp = tmp_path / "bed.npz", tmp_path / "bed.csv"
    out.write_bytes(b"old")
    _no_deposit(monkeypatch)
    rc, _, err = _cli(capsys, "deposit", "--count", "5", "--out", str(out), "--quiet")
    assert rc == 2 and "exists; give --force" in _one_line_error(err) and out.read_bytes() == b"old"
    monkeypatch.undo()
    exp.write_text("old")
    rc, _, err = _cli(capsys, "deposit", "--count", "5", "--out", str(tmp_path / "new.npz"), "--export", str(exp),
                      "--quiet")
    assert rc == 2 and "bed.csv exists" in err and not (tmp_path / "new.npz").exists()
    rc, _, err = _cli(capsys, "deposit", "--count", "5", "--out", str(out), "--export", str(exp), "--quiet",
                      "--force")
    assert rc == 0, err
    assert sdbd.load(out).n_bodies == 5 and exp.read_text().startswith("body,template")


def test_demo_into_a_non_empty_folder_needs_force(capsys, tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    rc, _, err = _cli(capsys, "demo", "--out", str(tmp_path), "--count", "10")
    assert rc == 2 and "not empty; give --force" in _one_line_error(err)


# ------------------------------------------------------------------ one format, one writer
def test_bed_to_npz_is_a_packing_file(tmp_path):
    from validation.bed import Bed

    from scipy.spatial.transform import Rotation

    # two rigid dimers, rotated, one across the periodic x boundary, and a single sphere
    q = np.array([[1.0, 0, 0, 0], [np.cos(0.4), 0, np.sin(0.4), 0], [1.0, 0, 0, 0]])
    body = np.array([[-0.4, 0, 0], [0.4, 0, 0]])
    com = np.array([[2.0, 2.0, 1.0], [0.1, 3.0, 2.0], [4.0, 4.0, 0.45]])
    c = np.vstack([com[k] + Rotation.from_quat(q[k, [1, 2, 3, 0]]).apply(body) for k in range(2)] + [com[2:]])
    r = np.array([0.5, 0.5, 0.5, 0.5, 0.45])
    bed = Bed(c, r, [0, 0, 1, 1, 2], box=(6, 6), periodic=(True, True), body_com=com, body_quat=q, engine="test")
    p = tmp_path / "bed.npz"
    bed.to_npz(p)
    pk = sdbd.load(p)
    assert pk.n_bodies == 3 and pk.engine == "test" and len(pk.templates) == 2
    # the packing's own geometry: body frame -> world gives back the spheres
    rot = Rotation.from_quat(np.asarray(pk.body_quat)[:, [1, 2, 3, 0]])
    for k in range(3):
        t = pk.templates[pk.body_template[k]]
        world = pk.body_com[k] + rot[k].apply(t.centers * pk.body_scale[k])
        np.testing.assert_allclose(world, pk.sphere_centers[pk.sphere_body == k], atol=1e-12)
    back = Bed.from_npz(p)
    np.testing.assert_array_equal(back.sphere_centers, c)
    np.testing.assert_allclose(back.body_com, com, atol=1e-12)
