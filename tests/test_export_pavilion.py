"""The pavilion example: a roof an architect can build, checked from the files it writes.

``hyparflow run examples/pavilion.json`` in a subprocess, then: the .npz net
passes the smoothness certificates (planar stars, conoidal strips, C1 joins),
has no singular faces, sits at real scale (exactly 30 m x 18 m in plan, corners 4 m and 8 m high,
20 x 12 panels of about 1.5 m) with ruling angles far from 0 and pi; the
panel schedule has one row per panel, named as the .3dm's patches; the .3dm
reads back with its patches on the net, facing the sky, and their schedule
as user text; the .obj faces up too; the .png exists and is sound.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nodes.geometry.analysis import c1_defect, conoidal_defect, ruling_angles, star_planarity
from nodes.geometry.lelievre import singular_faces
from nodes.geometry.types import TranslationalNet

ROOT = Path(__file__).resolve().parents[1]
_SCRIPT = Path(sys.executable).with_name("hyparflow")  # the console script `make demo` runs
HYPARFLOW = [str(_SCRIPT)] if _SCRIPT.is_file() else [sys.executable, "-m", "graph_engine"]
EXAMPLE = ROOT / "examples" / "pavilion.json"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    out = tmp_path_factory.mktemp("pavilion")
    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=os.environ.get("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow"))
    run = subprocess.run([*HYPARFLOW, "run", str(EXAMPLE), "--out", str(out)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "warning" not in run.stdout and "error" not in run.stdout, run.stdout
    return out


def test_writes_every_export(out):
    names = sorted(p.name for p in out.iterdir())
    assert names == ["pavilion.3dm", "pavilion.npz", "pavilion.obj", "pavilion.png", "pavilion_panels.csv"]


def test_net_is_smooth_at_real_scale(out):
    with np.load(out / "pavilion.npz") as data:
        f, u, v = data["points"], data["u"], data["v"]
    assert f.shape == (21, 13, 3)  # 20 x 12 panels
    lo, hi = f.reshape(-1, 3).min(axis=0), f.reshape(-1, 3).max(axis=0)
    # what the description says, in metres: plan exactly 30 x 18, low corners at 4 and high corners at 8
    assert np.allclose(lo, [0.0, 0.0, 4.0], rtol=0, atol=1e-9) and np.allclose(hi, [30.0, 18.0, 8.0], rtol=0, atol=1e-9)
    corners = f[[0, 0, -1, -1], [0, -1, 0, -1], 2]
    assert np.allclose(np.sort(corners), [4.0, 4.0, 8.0, 8.0], rtol=0, atol=1e-9), corners
    # the theorems (dimensionless, so scale-aware): planar stars, conoidal strips, C1 joins
    assert star_planarity(f).max() < 1e-12
    rows, cols = conoidal_defect(f)
    assert max(rows.max(), cols.max()) < 1e-12
    along_rows, along_cols = c1_defect(f, 5)
    assert max(along_rows.max(), along_cols.max()) < 1e-12
    # no singular faces of the co-normal net (fig. 3); the co-normals shipped with the net
    assert len(singular_faces(TranslationalNet(u, v))) == 0
    # decent panels: rulings far from parallel, sizes about 1.5 m
    angles = np.degrees(ruling_angles(f))
    assert 30.0 < angles.min() and angles.max() < 150.0
    edges = np.concatenate([np.linalg.norm(np.diff(f, axis=0), axis=-1).ravel(),
                            np.linalg.norm(np.diff(f, axis=1), axis=-1).ravel()])
    assert 1.2 < edges.min() and edges.max() < 1.8


def test_negative_control_a_moved_vertex_fails_the_certificates(out):
    with np.load(out / "pavilion.npz") as data:
        f = data["points"].copy()
    f[10, 6, 2] += 0.01  # one centimetre
    assert star_planarity(f).max() > 1e-4
    assert max(c1_defect(f, 5)[0].max(), c1_defect(f, 5)[1].max()) > 1e-4


def test_schedule_has_a_row_per_panel(out):
    with open(out / "pavilion_panels.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 240
    assert {(int(r["i"]), int(r["j"])) for r in rows} == {(i, j) for i in range(20) for j in range(12)}
    assert [r["id"] for r in rows] == [f"P {i}-{j}" for i in range(20) for j in range(12)]
    area = sum(float(r["area_m2"]) for r in rows)
    assert 500.0 < area < 600.0  # m^2: the roof is a gently curved 30 m x 18 m
    assert all(30.0 < float(r["ruling_angle_deg"]) <= 90.0 for r in rows)
    # the roof is symmetric about its two axes in plan: far fewer different panels than panels
    families = {int(r["family"]) for r in rows}
    assert families == set(range(len(families))) and len(families) <= 240 // 4 + 12


def test_rhino_model_carries_the_net(out):
    import rhino3dm

    with np.load(out / "pavilion.npz") as data:
        f = data["points"]
    model = rhino3dm.File3dm.Read(str(out / "pavilion.3dm"))
    assert model is not None
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Meters
    assert "Pavilion" in rhino3dm.File3dm.ReadNotes(str(out / "pavilion.3dm"))
    layers = [layer.FullPath for layer in model.Layers]
    assert layers[0] == "Pavilion roof: 20 x 12 hypar panels, 30 m x 18 m" and layers[1] == layers[0] + "::patches"
    patches = {o.Attributes.Name: o for o in model.Objects if o.Attributes.LayerIndex == 1}
    assert sorted(patches) == sorted(f"P {i}-{j}" for i in range(20) for j in range(12))
    srf = patches["P 19-11"].Geometry
    p = srf.PointAt(srf.Domain(0).T1, srf.Domain(1).T1)
    assert np.allclose([p.X, p.Y, p.Z], f[20, 12], atol=1e-9)
    # every panel faces the sky (the net's quads face down as built: normals=up turned them over)
    normals = np.array([[n.X, n.Y, n.Z] for n in (o.Geometry.NormalAt(0.5, 0.5) for o in patches.values())])
    assert normals[:, 2].min() > 0.9
    text = dict(patches["P 7-3"].Attributes.GetUserStrings())
    assert text["id"] == "P 7-3" and 1.0 < float(text["area"]) < 4.0 and text["units"] == "m, area m2, ruling_angle deg"
    assert patches["P 7-3"].Attributes.GetGroupList() == (7,)


def test_mesh_and_picture(out):
    from PIL import Image

    text = (out / "pavilion.obj").read_text()
    assert text.count("\nv ") + text.startswith("v ") == (20 * 6 + 1) * (12 * 6 + 1)
    normals = np.array([[float(x) for x in line.split()[1:]] for line in text.splitlines() if line.startswith("vn ")])
    assert normals[:, 2].min() > 0.9  # the mesh faces up too
    img = np.asarray(Image.open(out / "pavilion.png").convert("RGB"), dtype=float)
    assert img.shape == (1000, 1600, 3) and img.std() > 10.0
