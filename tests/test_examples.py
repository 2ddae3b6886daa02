"""Every examples/*.json through `hyparflow run` in a subprocess; its .npz checked by the smoothness certificates.

The runs happen once, in parallel threads (each a subprocess), in a module fixture;
the tests then read the reports and the written files.
"""
from __future__ import annotations

import concurrent.futures
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graph_engine.fileformat import dumps, load
from nodes.geometry.analysis import smoothness
from nodes.geometry.lelievre import lelievre
from nodes.geometry.types import TranslationalNet

ROOT = Path(__file__).resolve().parents[1]
_SCRIPT = Path(sys.executable).with_name("hyparflow")  # the console script `make demo` runs
HYPARFLOW = [str(_SCRIPT)] if _SCRIPT.is_file() else [sys.executable, "-m", "graph_engine"]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
NAMES = [p.stem for p in EXAMPLES]
TOL = 1e-9  # the certificates are dimensionless (unit vectors, radians), so this holds at any scale

REQUIRED = {"thomsen", "enneper", "twist", "shifted_origin", "bjorling", "diagonal_strips", "zigzag",
            "refinement", "vertical_axes", "clifford_sweep", "pavilion"}


def _run(path: Path, out: Path) -> dict:
    proc = subprocess.run(
        [*HYPARFLOW, "run", str(path), "--out", str(out), "--json"],
        capture_output=True, text=True, timeout=240, cwd=ROOT, env={**os.environ},
    )
    return {"returncode": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr, "out": out}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("examples")
    with concurrent.futures.ThreadPoolExecutor(max_workers=3) as pool:
        futures = {p.stem: pool.submit(_run, p, base / p.stem) for p in EXAMPLES}
        results = {name: f.result() for name, f in futures.items()}
    for r in results.values():
        r["report"] = json.loads(r["stdout"]) if r["stdout"].strip().startswith("{") else None
    return results


def _npz(runs, name: str, file: str | None = None):
    with np.load(runs[name]["out"] / (file or f"{name}.npz")) as data:
        return {k: data[k] for k in data.files}


def test_every_figure_has_an_example():
    assert REQUIRED <= set(NAMES), sorted(REQUIRED - set(NAMES))


@pytest.mark.parametrize("name", NAMES)
def test_example_runs_clean(runs, name):
    r = runs[name]
    assert r["returncode"] == 0, r["stderr"] + r["stdout"]
    report = r["report"]
    assert report is not None and report["exit_code"] == 0
    for nid, node in report["nodes"].items():
        assert node["state"] == "ok", (nid, node)
    g = load(ROOT / "examples" / f"{name}.json")
    assert g.meta.get("title") and len(g.meta.get("description", "")) > 40
    # every example ends in an export.array of its main net
    arrays = [n for n in g.node_ids() if g.node(n).type.type_id == "export.array"]
    assert arrays, name
    # a tidy left-to-right layout
    for link in g.links():
        assert g.node(link.src_node).pos[0] < g.node(link.dst_node).pos[0], link


@pytest.mark.parametrize("name", NAMES)
def test_example_net_is_smooth(runs, name):
    data = _npz(runs, name)
    f = data["points"]
    assert f.dtype == np.float64 and f.ndim == 3 and f.shape[2] == 3 and min(f.shape[:2]) >= 3
    s = smoothness(f)
    assert s["star_planarity"] < TOL and s["conoidal"] < TOL and s["c1_angle"] < TOL, s
    # negative control: one interior vertex moved off its tangent plane by a millionth of the size fails
    size = float(np.ptp(f.reshape(-1, 3), axis=0).max())
    i, j = f.shape[0] // 2, f.shape[1] // 2
    normal = np.cross(f[i + 1, j] - f[i - 1, j], f[i, j + 1] - f[i, j - 1])
    bent = f.copy()
    bent[i, j] += 1e-6 * size * normal / np.linalg.norm(normal)
    s = smoothness(bent)
    assert s["star_planarity"] > 100 * TOL and s["c1_angle"] > 100 * TOL, s
    # and the net is no flat sheet, for which the certificates hold trivially
    axis = f[:-1, :-1] - f[1:, :-1] + f[1:, 1:] - f[:-1, 1:]
    assert np.linalg.norm(axis, axis=-1).max() > 1e-3 * size
    if "conormals" in data:
        n = data["conormals"]
        assert n.shape == f.shape
        # the co-normals are translational and give the net back by the Lelievre equations (eq. 5)
        u, v = n[:, 0], n[0, :] - n[0, 0]
        assert np.allclose(u[:, None] + v[None, :], n, atol=1e-9 * np.abs(n).max())
        g = lelievre(TranslationalNet(u, v))
        d = g - f
        assert np.allclose(d, d[0, 0], atol=1e-9 * max(1.0, np.abs(f).max()))


def test_negative_control_a_perturbed_example_fails(runs):
    f = _npz(runs, "thomsen")["points"].copy()
    f[5, 7] += 1e-6 * np.abs(f).max()
    s = smoothness(f)
    assert s["star_planarity"] > TOL and s["c1_angle"] > TOL


def test_thomsen_writes_the_five_files(runs):
    out = runs["thomsen"]["out"]
    for ext in ("3dm", "obj", "npz", "csv", "png"):
        p = out / f"thomsen.{ext}"
        assert p.is_file() and p.stat().st_size > 100, p
    rows = (out / "thomsen.csv").read_text().splitlines()
    assert rows[0].startswith("id,i,j,c00_x_m") and len(rows) == 1 + 16 * 16
    assert len({r.split(",")[-1] for r in rows[1:]}) == 64  # panel families: the symmetric net's 256 panels, 64 parts
    outs = runs["thomsen"]["report"]["outputs"]
    assert outs["panel_count"] == 256 and outs["c1_angle"] < TOL and outs["min_ruling_angle"] > 70
    assert _npz(runs, "thomsen")["points"].shape == (17, 17, 3)


def test_shifted_origin_is_the_original_plus_a_flat_net(runs):
    data = _npz(runs, "shifted_origin")
    orig = _npz(runs, "shifted_origin", "shifted_origin_original.npz")
    v = np.array(load(ROOT / "examples" / "shifted_origin.json").node("shift").params["vector"])
    n = orig["conormals"]
    w = n[:, :1] - n[:1, :]  # u_i - v_j up to a constant
    d = data["points"] - orig["points"] - np.cross(v, w)
    assert np.allclose(d, d[0, 0])
    assert np.allclose(data["conormals"], n + v)


def test_twist_turns_the_boundary_by_the_bend(runs):
    f = _npz(runs, "twist")["points"]
    bend = load(ROOT / "examples" / "twist.json").node("bend").params["value"]
    a, b = f[0, -1] - f[0, 0], f[-1, -1] - f[-1, 0]
    angle = np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a[:2] @ b[:2]))
    assert abs(abs(angle) - bend) < 0.15 * bend  # fig. 6: roughly the bending angle


@pytest.mark.parametrize("name, node", [("bjorling", "diagonal"), ("diagonal_strips", "diagonal")])
def test_diagonal_is_reproduced(runs, name, node):
    f = _npz(runs, name)["points"]
    diag = np.array(load(ROOT / "examples" / f"{name}.json").node(node).params["points"])
    k = np.arange(len(diag))
    assert np.allclose(f[k, k], diag)


def test_zigzag_polygon_is_in_the_net(runs):
    from graph_engine import Evaluator

    g = load(ROOT / "examples" / "zigzag.json")
    ev = Evaluator(g)
    ev.evaluate(["polygon"])
    z = ev.value("polygon", "curve")
    f = _npz(runs, "zigzag")["points"]
    k = np.arange(f.shape[0])
    assert np.allclose(f[k, k], z[0::2]) and np.allclose(f[k[:-1], k[:-1] + 1], z[1::2])


def test_refinement_keeps_the_corners(runs):
    f = _npz(runs, "refinement")["points"]
    coarse = _npz(runs, "refinement", "refinement_coarse.npz")["points"]
    assert coarse.shape == (3, 3, 3) and f.shape == (9, 9, 3)
    for i, j in ((0, 0), (-1, 0), (0, -1), (-1, -1)):
        assert np.allclose(f[i, j], coarse[i, j])


def test_vertical_axes_meet_the_corner_heights(runs):
    f = _npz(runs, "vertical_axes")["points"]
    p = load(ROOT / "examples" / "vertical_axes.json").node("roof").params
    assert np.allclose([f[0, 0, 2], f[-1, 0, 2], f[-1, -1, 2], f[0, -1, 2]],
                       [p["height_00"], p["height_m0"], p["height_mn"], p["height_0n"]])
    axis = f[:-1, :-1] - f[1:, :-1] + f[1:, 1:] - f[:-1, 1:]
    assert np.abs(axis[..., :2]).max() < 1e-9 * np.abs(axis[..., 2]).min()  # every patch axis vertical
    assert runs["vertical_axes"]["report"]["outputs"]["max_axis_tilt"] < 1e-6


def test_clifford_sweep_has_constant_relative_curvature(runs):
    outs = runs["clifford_sweep"]["report"]["outputs"]
    tau = load(ROOT / "examples" / "clifford_sweep.json").node("sweep").params["tau"]
    assert outs["K"] == pytest.approx(-tau * tau)
    assert outs["K_measured"] == pytest.approx(-tau * tau, abs=1e-9)
    assert outs["K_spread"] < 1e-9 and outs["tau"] == pytest.approx(tau)


def _builder():
    spec = importlib.util.spec_from_file_location("build_examples", ROOT / "examples" / "build_examples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_files_are_what_the_builder_writes():
    mod = _builder()
    mod.ZIGZAG_OTHER = mod._zigzag_other()
    for name, make in mod.EXAMPLES.items():
        text = (ROOT / "examples" / f"{name}.json").read_text(encoding="utf-8")
        assert dumps(make()) == text, f"examples/{name}.json is out of date: run python examples/build_examples.py"
        assert dumps(load(ROOT / "examples" / f"{name}.json")) == text  # load -> save round trip is byte-stable


@pytest.mark.parametrize("end", ["min", "max"])
def test_twist_runs_at_the_ends_of_its_slider(tmp_path, end):
    bend = load(ROOT / "examples" / "twist.json").node("bend").params[end]
    proc = subprocess.run([*HYPARFLOW, "run", str(ROOT / "examples" / "twist.json"), "--out", str(tmp_path),
                           "--set", f"bend={bend}"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_enneper_count_and_size_drive_both_directions(tmp_path):
    proc = subprocess.run([*HYPARFLOW, "run", str(ROOT / "examples" / "enneper.json"), "--out", str(tmp_path),
                           "--set", "count=7", "--set", "size=0.3"], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with np.load(tmp_path / "enneper.npz") as data:
        u, v = data["u"], data["v"]
        assert data["points"].shape == (7, 7, 3)
    assert np.allclose([u[0, 0], u[-1, 0], v[0, 1] - v[0, 1] * 0, v[-1, 1]], [-0.3, 0.3, -0.3, 0.3])
