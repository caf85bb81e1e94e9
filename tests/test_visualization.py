"""Visualization: surface meshes lie on the surfaces, figures are written, Meshcat HTML export."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from rolling_drake.geometry import Plane, Sphere, Torus
from rolling_drake.kinematics import RollingPair
from rolling_drake.visualization import (
    ExportDynamicMeshcatAnimation,
    ExportMeshcatAnimation,
    MeshcatUnavailableError,
    SampleSurfaceMesh,
    SaveDynamicPlanFigure,
    SaveDynamicTrajectoryFigure,
    SaveStabilizationFigure,
    SaveTrajectoryFigure,
    StartMeshcat,
    SurfaceSampleRanges,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _equator_roll(num=61):
    # Fig 3.3 in closed form: v_o = pi t, v_h = -pi t / 3, the rest constant.
    t = np.linspace(0.0, 1.0, num)
    q = np.zeros((num, 5))
    q[:, 0] = q[:, 2] = math.pi / 2
    q[:, 1], q[:, 3] = math.pi * t, -math.pi * t / 3
    return RollingPair(object=Sphere(1.0), hand=Sphere(3.0)), t, q


def test_sphere_mesh_vertices_lie_on_the_sphere_and_faces_are_valid():
    vertices, faces, grid = SampleSurfaceMesh(Sphere(2.0), num_u=12, num_v=16)
    assert vertices.shape == (12 * 16, 3) and grid.shape == (12, 16, 3)
    np.testing.assert_allclose(np.linalg.norm(vertices, axis=1), 2.0, rtol=1e-12)
    assert faces.dtype == np.int32 and faces.shape == (2 * 11 * 15, 3)
    assert faces.min() == 0 and faces.max() == vertices.shape[0] - 1
    # No degenerate triangles away from the (inset) poles.
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    assert np.all(np.linalg.norm(np.cross(b - a, c - a), axis=1) > 0)


def test_torus_mesh_covers_the_full_periodic_ranges():
    torus = Torus(3.0, 1.0)
    (u_lo, u_hi), (v_lo, v_hi) = SurfaceSampleRanges(torus)
    assert (u_lo, u_hi) == torus.u_range and (v_lo, v_hi) == torus.v_range
    vertices, _, _ = SampleSurfaceMesh(torus, num_u=20, num_v=10)
    rho = np.hypot(vertices[:, 0], vertices[:, 1])
    np.testing.assert_allclose((rho - 3.0) ** 2 + vertices[:, 2] ** 2, 1.0, rtol=1e-12)


def test_unbounded_plane_gets_a_patch_around_the_contact_path():
    path = np.array([[2.0, -1.0], [4.0, 1.0]])
    (u_lo, u_hi), (v_lo, v_hi) = SurfaceSampleRanges(Plane(), path, half_width=1.0)
    assert all(math.isfinite(x) for x in (u_lo, u_hi, v_lo, v_hi))
    assert u_lo <= 2.0 - 1.0 and u_hi >= 4.0 + 1.0 and v_lo <= -2.0 and v_hi >= 2.0


def test_trajectory_figure_is_written(tmp_path):
    pair, t, q = _equator_roll()
    path = SaveTrajectoryFigure(tmp_path / "roll.png", pair, t, q, q_goal=q[-1], title="Fig 3.3")
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000


def test_trajectory_figure_on_a_plane(tmp_path):
    pair = RollingPair(object=Sphere(1.0), hand=Plane())
    t = np.linspace(0.0, 1.0, 21)
    q = np.zeros((21, 5))
    q[:, 0], q[:, 1], q[:, 3] = math.pi / 2, 2.0 * t, -2.0 * t
    path = SaveTrajectoryFigure(tmp_path / "plane.png", pair, t, q)
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_meshcat_refused_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    with pytest.raises(MeshcatUnavailableError, match="Meshcat could not start"):
        StartMeshcat()


def test_stabilization_figure_is_written(tmp_path):
    t = np.linspace(0.0, 1.0, 51)
    eps0 = np.array([0.1, 0.05, -0.05, -0.1, 0.0])
    closed = np.outer(np.exp(-5 * t), eps0)
    opened = np.tile(eps0, (t.size, 1))
    path = SaveStabilizationFigure(tmp_path / "stab.png", (t, opened), (t, closed), title="x")
    assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 20_000


def test_dynamic_plan_figure_is_written(tmp_path):
    t = np.linspace(0.0, 2.0, 21)
    names = ("theta_sh", "beta_sh", "u_o", "v_o", "u_h", "v_h", "psi", "w_sh_x")
    states = np.column_stack([np.sin(t + k) for k in range(len(names))])
    controls = np.column_stack([np.cos(t), -np.cos(t)])
    path = SaveDynamicPlanFigure(
        tmp_path / "plan.png",
        t,
        states,
        controls,
        state_names=names,
        input_names=("alpha_x", "alpha_y"),
        normal_force=0.49 + 0.01 * np.sin(t),
        friction_ratio=0.1 * t,
    )
    assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 20_000
    # Without names and margins it still draws.
    path = SaveDynamicPlanFigure(tmp_path / "plain.png", t, states, controls)
    assert path.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.meshcat
def test_meshcat_animation_exports_standalone_html(tmp_path):
    pair, t, q = _equator_roll()
    try:
        meshcat = StartMeshcat()
    except MeshcatUnavailableError as e:  # run with DRAKE_ALLOW_NETWORK=meshcat (as CI does)
        pytest.skip(str(e))
    path = ExportMeshcatAnimation(tmp_path / "animation.html", pair, t, q, fps=30, meshcat=meshcat)
    html = path.read_text()
    assert "<html" in html[:2000].lower() and len(html) > 100_000
    # The scene holds both bodies and the object's animated pose.
    for name in ("rolling/hand/surface", "rolling/object/surface", "rolling/object"):
        assert meshcat.HasPath(f"/{name}"), name


def _ball_on_spinning_plate(num=81):
    # Sec 5.6.3 in closed form: the contact circles (1, 0) at 2 rad/s; the plate spins at 7.
    t = np.linspace(0.0, 1.0, num)
    p_S = np.stack([1 - np.cos(2 * t), -np.sin(2 * t), np.zeros(num)], axis=1)
    q = np.zeros((num, 5))
    q[:, 0] = math.pi / 2
    q[:, 1] = t
    X_SH = [RigidTransform(RollPitchYaw(0, 0, 7 * ti), [0, 0, 0]) for ti in t]
    q[:, 2:4] = [(X.inverse() @ p)[:2] for X, p in zip(X_SH, p_S, strict=True)]
    X_SO = [RigidTransform(p + [0, 0, 2.0]) for p in p_S]
    pair = RollingPair(object=Sphere(2.0), hand=Plane())
    wrench = np.tile([0, 0, 0, 4.0, 0, 9.81], (num, 1))
    return pair, t, q, p_S, wrench, X_SO, X_SH


def test_dynamic_trajectory_figure_is_written(tmp_path):
    pair, t, q, p_S, wrench, _, _ = _ball_on_spinning_plate()
    path = SaveDynamicTrajectoryFigure(tmp_path / "dyn.png", pair, t, q, p_S, wrench, title="x")
    assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 20_000
    # Without a wrench the last panel shows the contact height instead.
    path = SaveDynamicTrajectoryFigure(tmp_path / "dyn2.png", pair, t, q, p_S)
    assert path.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.meshcat
def test_dynamic_meshcat_animation_moves_object_and_hand(tmp_path):
    pair, t, q, p_S, _, X_SO, X_SH = _ball_on_spinning_plate()
    try:
        meshcat = StartMeshcat()
    except MeshcatUnavailableError as e:  # run with DRAKE_ALLOW_NETWORK=meshcat (as CI does)
        pytest.skip(str(e))
    path = ExportDynamicMeshcatAnimation(
        tmp_path / "dyn.html", pair, t, q, X_SO, X_SH, contact_point_space=p_S, meshcat=meshcat
    )
    html = path.read_text()
    assert "<html" in html[:2000].lower() and len(html) > 100_000
    for name in ("rolling/hand/surface", "rolling/object/surface", "rolling/space_contact_path"):
        assert meshcat.HasPath(f"/{name}"), name
