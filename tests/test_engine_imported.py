"""The engine baseline on imported trials: real pybullet runs of the "imported" world (sim/imported.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from predictors.datasets import MITPUSH_THICKNESS, shape_mesh
from predictors.errors import BadInput
from predictors.formats.trial import FingerGeometry, load_trial, write_trial_files
from predictors.formats.tum import read_tum
from predictors.zhou import planar_pose
from pushtrack.cli import main
from sim.footprint import Footprint, NotAPrism, convex_parts, footprint_of, support_corners, wall_pieces
from sim.imported import ImportedEnginePredictor, load_imported_world, trial_friction

DATA = Path(__file__).parent / "data"
RADIUS = 0.00475
Z = MITPUSH_THICKNESS / 2


def synthetic_trial(directory: Path, mesh: trimesh.Trimesh, p_world_probe: np.ndarray, *, rate: float = 15.0,
                    radius: float = RADIUS, meta_extra: dict | None = None) -> Path:
    """A trial of ``mesh`` at the origin, pushed by a vertical probe along ``p_world_probe`` (T+1, 3)."""
    directory.mkdir(parents=True)
    t = np.arange(len(p_world_probe)) / rate
    T_finger = np.repeat(np.eye(4)[None], len(t), axis=0)
    T_finger[:, :3, 3] = p_world_probe
    meta = {"dt": 1 / rate, "steps": len(t) - 1, "world": "imported",
            "object": {"name": "test", "mesh": "object.obj", "mass": 0.8},
            "finger": FingerGeometry("cylinder", radius=radius, length=MITPUSH_THICKNESS).to_meta(),
            "ground_truth_steps": [0, len(t) - 1], **(meta_extra or {})}
    write_trial_files(directory, meta=meta, t=t, T_world_finger=T_finger,
                      T_world_object=planar_pose(np.zeros((2, 3)), z=-mesh.bounds[0, 2]), t_object=t[[0, -1]],
                      mesh=mesh)
    return directory


def central_push(tmp_path: Path, shape: str, face: float, *, x: float = 0.0, gap: float = 0.001,
                 steps: int = 30) -> Path:
    """The probe starts ``gap`` from the face at y = ``face`` and pushes it along -y at 10 mm/s."""
    t = np.arange(steps + 1) / 15
    p = np.column_stack([np.full_like(t, x), face + RADIUS + gap - 0.01 * t, np.full_like(t, Z)])
    return synthetic_trial(tmp_path / shape, shape_mesh(shape), p)


def predict(path: Path, **world) -> np.ndarray:
    w, overridden = load_imported_world()
    if world:
        from dataclasses import replace

        w = replace(w, **world)
    return ImportedEnginePredictor(w, overridden=overridden).predict(load_trial(path),
                                                                     rng=np.random.default_rng(0)).T_world_object


@pytest.mark.parametrize("shape, face", [
    ("rect1", 0.045),                                   # one piece, at the link's origin
    ("tri1", 0.045),                                    # one piece, the centroid off the origin
    ("hex", 0.0605 * np.cos(np.pi / 6)),                # two pieces
    ("ellip1", 0.0525)])                                # four support corners and a wall piece
def test_the_probe_touches_the_outline_where_the_real_one_does(tmp_path, shape, face):
    x = shape_mesh(shape).center_mass[0]  # through the centroid (tri1's is not at its frame's origin)
    T = predict(central_push(tmp_path, shape, face, x=x))
    # the probe closes the 1 mm gap in 1.5 steps, then pushes the object ahead of it at 0.667 mm a step
    pushed = -T[:, 1, 3] * 1000
    np.testing.assert_allclose(pushed[:2], 0.0, atol=0.01)
    assert pushed[2] == pytest.approx(0.333, abs=0.06) and pushed[3] == pytest.approx(1.0, abs=0.06)
    # at the end the probe's surface is within 0.03 mm of the face (no 1 mm margin between them)
    probe_surface = face + 0.001 - 0.01 * 30 / 15
    assert (face + T[-1, 1, 3]) - probe_surface == pytest.approx(0.0, abs=3e-5)
    # it rests on the table (it dips 0.06 mm in the first step: it starts exactly touching) and stays flat
    assert np.abs(T[:, 2, 3] - Z).max() < 1e-4 and np.arccos(min(1.0, T[:, 2, 2].min())) < np.radians(0.05)
    if shape != "tri1":  # a symmetric push: no turn, no drift
        assert abs(T[-1, 0, 3]) < 5e-5 and abs(np.arctan2(T[-1, 1, 0], T[-1, 0, 0])) < np.radians(0.05)


def test_at_rest_when_the_probe_is_far(tmp_path):
    t = np.arange(31) / 15
    p = np.column_stack([0.3 + 0.01 * t, np.zeros_like(t), np.full_like(t, Z)])
    T = predict(synthetic_trial(tmp_path / "far", shape_mesh("tri1"), p))
    assert np.linalg.norm(T[:, :2, 3] - T[0, :2, 3], axis=1).max() < 1e-4
    assert np.degrees(np.abs(np.arctan2(T[:, 1, 0], T[:, 0, 0]))).max() < 0.05


def test_step_size_does_not_change_a_central_push(tmp_path):
    path = central_push(tmp_path, "rect1", 0.045, x=0.01)  # off-centre: it turns
    a, b = predict(path), predict(path, physics_hz=1000.0)
    assert np.degrees(abs(np.arctan2(a[-1, 1, 0], a[-1, 0, 0]))) > 0.5
    np.testing.assert_allclose(a[-1, :3, 3], b[-1, :3, 3], atol=1e-4)


def corner_loads(tmp_path: Path, shape: str, **world) -> np.ndarray:
    """The normal forces (N) the ground puts on the object after it rests 1 s, one per contact."""
    from dataclasses import replace

    from sim._pybullet import pb
    from sim.imported import _ground_urdf, _Scene, object_urdf

    t = np.arange(4) / 15
    p = np.column_stack([0.3 + 0 * t, 0 * t, 0 * t + Z])  # far away
    trial = load_trial(synthetic_trial(tmp_path / f"{shape}_{len(world)}", shape_mesh(shape), p))
    w = replace(load_imported_world()[0], **world)
    c = pb.connect(pb.DIRECT)
    try:
        urdf = object_urdf(trial.mesh, 0.8, tmp_path, where="object.obj")
        scene = _Scene(c, w, urdf, _ground_urdf(tmp_path, w), trial, 0.3, 0.25, physics_hz=w.physics_hz,
                       p_probe_start=p[0])
        for _ in range(round(w.physics_hz)):
            pb.stepSimulation(physicsClientId=c)
        return np.array([cp[9] for cp in pb.getContactPoints(scene.body, scene.ground, physicsClientId=c)])
    finally:
        pb.disconnect(c)


@pytest.mark.parametrize("shape, corners", [("rect2", 4), ("hex", 6), ("ellip1", 4)])
def test_each_corner_carries_its_share_at_any_step_size(tmp_path, shape, corners):
    """A flat object on more than three corners is statically indeterminate; the compliant ground makes the
    share determinate (on rigid contacts Bullet's solver gave a hexagon's corners 0.2-3.1 N, an ellipse's
    1.56 / 2.36 N, and other shares at other step sizes)."""
    weight = 0.8 * 9.81
    for hz in (240.0, 1000.0):
        loads = corner_loads(tmp_path / str(hz), shape, physics_hz=hz)
        assert len(loads) == corners
        np.testing.assert_allclose(loads, weight / corners, rtol=0.01)


def test_engine_on_a_real_zhou_push_through_the_cli(tmp_path, capsys):
    assert main(["import", "zhou", str(DATA / "plywood_tri1_quadratic_v10.mat"), "--out", str(tmp_path / "set")]) == 0
    trial = tmp_path / "set" / "push_0000"
    assert main(["predict", str(trial), "--predictor", "engine", "--out", str(tmp_path / "p.txt")]) == 0
    t, T = read_tum(tmp_path / "p.txt")
    loaded = load_trial(trial)
    assert len(T) == loaded.steps + 1 and t == pytest.approx(loaded.t)
    np.testing.assert_allclose(T[0], loaded.T_world_object_initial, atol=1e-8)
    _, truth = loaded.known_ground_truth()
    moved = np.linalg.norm(truth[1, :2, 3] - truth[0, :2, 3])
    assert np.linalg.norm(T[-1, :2, 3] - T[0, :2, 3]) > 0.5 * moved  # it pushes the object along
    assert main(["evaluate", str(trial), "--predictor", "engine", "--json", str(tmp_path / "r.json"),
                 "--jobs", "1"]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["E_av"] is None and r["E_f"] is not None and r["final_position_error_m"] < moved


def test_engine_on_an_imported_mit_push(tmp_path):
    assert main(["import", "mitpush", str(DATA / "mit-push-plywood-hex-sample.json"), "--shape", "hex",
                 "--out", str(tmp_path / "hex")]) == 0
    T = predict(tmp_path / "hex")
    truth = load_trial(tmp_path / "hex").ground_truth()
    assert T.shape == truth.shape
    assert np.linalg.norm(T[-1, :2, 3] - T[0, :2, 3]) > 0.02  # the hexagon travels 42 mm in the log


def test_friction_from_the_config_then_the_trial_then_the_defaults(tmp_path):
    path = central_push(tmp_path, "rect1", 0.045)
    meta = json.loads((path / "meta.json").read_text())
    meta["friction"] = {"probe": 0.4}
    (path / "meta.json").write_text(json.dumps(meta))
    trial = load_trial(path)
    shipped, none = load_imported_world()
    assert trial_friction(trial, shipped, none) == (shipped.ground_friction, 0.4)
    (tmp_path / "e.yaml").write_text("probe_friction: 0.1\nground_friction: 0.2\n")
    given, overridden = load_imported_world(tmp_path / "e.yaml")
    assert trial_friction(trial, given, overridden) == (0.2, 0.1)


def test_bad_engine_config(tmp_path):
    (tmp_path / "e.yaml").write_text("physics_hz: 10\n")
    with pytest.raises(BadInput, match="physics_hz must be at least 60"):
        load_imported_world(tmp_path / "e.yaml")
    (tmp_path / "f.yaml").write_text("probe_colour: 1\n")
    with pytest.raises(BadInput, match="unknown key probe_colour"):
        load_imported_world(tmp_path / "f.yaml")


def expect_exit_2(capsys, trial: Path, match: str) -> None:
    assert main(["predict", str(trial), "--predictor", "engine", "--out", str(trial.parent / "p.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pushtrack predict: error: ") and match in err, err
    assert not (trial.parent / "p.txt").exists()


def test_a_mesh_it_cannot_build(tmp_path, capsys):
    from sim.objects import load_object

    mesh = load_object("polyflap").mesh  # two plates at 90 degrees: not a prism along z, not convex
    assert mesh.is_watertight and not mesh.is_convex
    t = np.arange(4) / 15
    p = np.column_stack([0.3 + t, 0 * t, 0 * t + 0.01])
    trial = synthetic_trial(tmp_path / "polyflap", mesh, p)
    expect_exit_2(capsys, trial, "builds a vertical prism (a footprint extruded along z) or a convex mesh;"
                                 " this mesh is neither")
    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=MITPUSH_THICKNESS)  # a prism with a hole
    p[:, 2] = Z
    trial = synthetic_trial(tmp_path / "ring", ring, p)
    expect_exit_2(capsys, trial, "this mesh is neither (its bottom face has 2 outlines")


def test_a_trial_without_a_mass_it_can_simulate(tmp_path, capsys):
    t = np.arange(4) / 15
    p = np.column_stack([0.2 + 0.01 * t, 0 * t, 0 * t + Z])
    trial = synthetic_trial(tmp_path / "massless", shape_mesh("rect1"), p)
    meta = json.loads((trial / "meta.json").read_text())
    meta["object"]["mass"] = 0
    (trial / "meta.json").write_text(json.dumps(meta))
    expect_exit_2(capsys, trial, "object.mass must be a positive number to simulate it, got 0")


def test_a_probe_it_cannot_model(tmp_path, capsys):
    t = np.arange(4) / 15
    p = np.column_stack([0.2 + 0.01 * t, 0 * t, 0 * t + Z])
    thin = synthetic_trial(tmp_path / "thin", shape_mesh("rect1"), p, radius=0.001)
    expect_exit_2(capsys, thin, "models a probe thicker than 1.5 mm in radius")
    tilted = synthetic_trial(tmp_path / "tilted", shape_mesh("rect1"), p)
    lines = (tilted / "finger.txt").read_text().splitlines()
    # lean the probe 10 degrees about x at step 2
    q = np.array([np.sin(np.radians(5)), 0, 0, np.cos(np.radians(5))])
    fields = lines[3].split()
    lines[3] = " ".join(fields[:4] + [f"{v:.9g}" for v in q])
    (tilted / "finger.txt").write_text("\n".join(lines) + "\n")
    expect_exit_2(capsys, tilted, "drives a vertical probe; at step 2 its axis leans 10.0 degrees")


def test_the_katana_trials_still_need_their_finger(tmp_path):
    from sim.engine import EnginePredictor

    sample = Path(__file__).parents[1] / "recordings" / "sample" / "trial_0000"
    meta = json.loads((sample / "meta.json").read_text())
    assert meta["finger"]["shape"] == "sphere_rod"
    assert isinstance(EnginePredictor().imported, ImportedEnginePredictor)


# -- the footprint decomposition (no pybullet) --------------------------------------------------------


def area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("outline", [
    [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)],                       # L
    [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)]])      # U
def test_non_convex_outlines_become_convex_pieces(outline):
    xy = np.array(outline, dtype=float) * 0.01
    footprint = Footprint(xy, 0.0, 0.01)
    assert not footprint.convex
    parts = convex_parts(xy)
    assert sum(area(xy[p]) for p in parts) == pytest.approx(area(xy), rel=1e-12)
    pieces = wall_pieces(footprint)
    for piece in pieces:
        assert area(piece) > 0 and Footprint(piece, 0.0, 0.01).convex
    assert np.array_equal(support_corners(footprint), xy)  # it stands on every corner


def test_footprint_of_prisms_and_not_prisms():
    fp = footprint_of(shape_mesh("hex"))
    assert len(fp.outline) == 6 and fp.convex and area(fp.outline) > 0
    assert (fp.z_min, fp.z_max) == pytest.approx((-Z, Z))
    assert len(footprint_of(shape_mesh("rect2")).outline) == 4
    with pytest.raises(NotAPrism, match="two heights"):
        footprint_of(trimesh.creation.icosphere())
    annulus = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.01)
    with pytest.raises(NotAPrism, match="2 outlines"):
        footprint_of(annulus)
    smooth = support_corners(footprint_of(shape_mesh("ellip1")))
    np.testing.assert_allclose(smooth, [[0.0525, 0], [0, 0.0525], [-0.0525, 0], [0, -0.0525]], atol=1e-12)
    hexagon = footprint_of(shape_mesh("hex"))
    assert np.array_equal(support_corners(hexagon), hexagon.outline)
    assert [len(p) for p in wall_pieces(hexagon)] == [6]
