"""The arm scene from the robot config: node names, link lengths, poses composed through the
scene graph equal the forward kinematics, limits, workspace (5 deg grid) and its part inside
the patient's ROM, the patient's arm on the handle, layers, camera framing."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
import viser
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.viz.geometry import arc_segments, polyline_segments, reach_pose
from backend.viz.scene import ArmScene, PatientArm
from backend.viz.style import NODES, STATE_COLOURS, STATE_NAMES, state_name
from controller.kinematics.planar import fk
from controller.model.params import default_robot
from controller.model.patient import PatientEnvelope

ENV = PatientEnvelope(
    math.radians(-100), math.radians(40), math.radians(10), math.radians(130), 0.08
)


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def scene(server: viser.ViserServer) -> ArmScene:
    server.scene.reset()
    sc = ArmScene(server, default_robot(), title="test")
    sc.build()
    return sc


def _quat_z(wxyz: np.ndarray) -> float:
    w, x, y, z = (float(v) for v in wxyz)
    assert abs(x) < 1e-12 and abs(y) < 1e-12  # rotations about z only
    return 2 * math.atan2(z, w)


def _world(sc: ArmScene, chain: list[str], local: tuple[float, float, float]) -> np.ndarray:
    """Compose the poses of ``chain`` (root first) applied to ``local``: planar rotations about
    z and translations, as the viewer does."""
    p = np.asarray(local, dtype=float)
    for name in reversed(chain):
        node = sc.nodes[name]
        a = _quat_z(node.wxyz)
        c, s = math.cos(a), math.sin(a)
        p = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]) + np.asarray(node.position)
    return p


def test_server_is_loopback_on_its_own_port(server: viser.ViserServer) -> None:
    assert server.get_host() == "127.0.0.1"
    assert server.get_port() > 0


def test_nodes_and_lengths_from_the_config(scene: ArmScene) -> None:
    m = default_robot()
    keys = (
        "base rod shoulder elbow upper_link forearm_link handle shoulder_limits elbow_limits"
        " workspace workspace_boundary reference target trail status_lamp status_label ghost"
    )
    for key in keys.split():
        assert NODES[key] in scene.nodes, key
    assert np.allclose(scene.nodes[NODES["elbow"]].position, (m.l1, 0, 0))
    assert scene.nodes[NODES["upper_link"]].height == pytest.approx(m.l1)
    assert scene.nodes[NODES["forearm_link"]].height == pytest.approx(m.l2)
    assert np.allclose(scene.nodes[NODES["handle"]].position[:2], (m.l2, 0))
    # a different robot file gives a different arm
    long = replace(m, l1=0.5, l2=0.45)
    other = ArmScene(scene.server, long)
    other.build()
    assert np.allclose(other.nodes[NODES["elbow"]].position, (0.5, 0, 0))
    assert other.nodes[NODES["forearm_link"]].height == pytest.approx(0.45)


@settings(max_examples=40, deadline=None)
@given(q1=st.floats(math.radians(-110), math.radians(90)), q2=st.floats(0.0, math.radians(160)))
def test_scene_graph_pose_equals_fk(server: viser.ViserServer, q1: float, q2: float) -> None:
    server.scene.reset()
    sc = ArmScene(server, default_robot())
    sc.build()
    m = sc.model
    sc.set_pose(q1, q2)
    chain = [NODES["shoulder"], NODES["elbow"]]
    tip = _world(sc, chain, (m.l2, 0.0, 0.0))
    x, y = fk(q1, q2, m.l1, m.l2)
    assert tip[:2] == pytest.approx((x, y), abs=1e-9)
    elbow = _world(sc, [NODES["shoulder"]], (m.l1, 0.0, 0.0))
    assert elbow[:2] == pytest.approx((m.l1 * math.cos(q1), m.l1 * math.sin(q1)), abs=1e-9)


def test_limit_arcs_span_the_joint_ranges(scene: ArmScene) -> None:
    m = scene.model
    seg = np.asarray(scene.nodes[NODES["shoulder_limits"]].points)
    ang = np.arctan2(seg[:-2, :, 1], seg[:-2, :, 0])
    assert ang.min() == pytest.approx(m.shoulder.lower, abs=1e-6)
    assert ang.max() == pytest.approx(m.shoulder.upper, abs=1e-6)
    el = scene.nodes[NODES["elbow_limits"]]
    assert np.allclose(el.position, (m.l1, 0, 0))  # centred on the elbow, in the shoulder frame
    a = np.arctan2(np.asarray(el.points)[:-2, :, 1], np.asarray(el.points)[:-2, :, 0])
    assert a.min() == pytest.approx(m.elbow.lower, abs=1e-6)
    assert a.max() == pytest.approx(m.elbow.upper, abs=1e-6)


def test_workspace_5deg_and_rom_part(scene: ArmScene) -> None:
    pts = np.asarray(scene.nodes[NODES["workspace"]].points)
    assert pts.shape == (41 * 33, 3)  # 5 deg grid of -110..90 x 0..160 (incl. limits)
    scene.set_patient(PatientArm(0.30, 0.34, ENV))
    inside = np.asarray(scene.nodes[NODES["workspace_rom"]].points)
    q = scene.workspace_q
    brute = sum(
        1
        for a, b in q
        if ENV.shoulder_min - 1e-9 <= a <= ENV.shoulder_max + 1e-9
        and ENV.elbow_min - 1e-9 <= b <= ENV.elbow_max + 1e-9
    )
    assert inside.shape[0] == brute > 0
    assert NODES["shoulder_rom"] in scene.nodes and NODES["elbow_rom"] in scene.nodes
    scene.set_patient(None)
    for key in ("workspace_rom", "shoulder_rom", "elbow_rom", "patient"):
        assert NODES[key] not in scene.nodes


def test_patient_hand_on_the_handle(scene: ArmScene) -> None:
    scene.set_patient(PatientArm(0.30, 0.34, ENV))
    for q in ((-1.2, 1.4), (-0.3, 0.8), (0.5, 1.9)):
        scene.set_pose(*q)
        view = scene.patient_view
        assert view is not None
        hx, hy = scene.live.handle_xy()
        px, py = fk(view.q[0], view.q[1], 0.30, 0.34)
        if math.hypot(hx, hy) <= 0.64:
            assert (px, py) == pytest.approx((hx, hy), abs=1e-9)
        assert view.q[1] >= 0.0  # elbow-flexion branch


def test_reach_pose_out_of_reach_points_at_target() -> None:
    q1, q2 = reach_pose(2.0, 0.0, 0.3, 0.3)
    assert (q1, q2) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_layers_hide_groups(scene: ArmScene) -> None:
    scene.set_layer("workspace", False)
    assert scene.nodes["/workspace"].visible is False
    scene.set_layer("limits", False)
    assert scene.nodes["/limits"].visible is False
    assert scene.nodes[NODES["elbow_limits"]].visible is False
    scene.set_layer("rom", False)
    scene.set_patient(PatientArm(0.30, 0.34, ENV))  # a new patient keeps the choice
    assert scene.nodes[NODES["elbow_rom"]].visible is False
    with pytest.raises(ValueError, match="layer must be one of"):
        scene.set_layer("nope", True)


def test_camera_frames_the_sagittal_plane(scene: ArmScene) -> None:
    """From +z looking at the workspace centre, +y up (x to the right): every workspace point
    and the base fall inside the vertical field of view."""
    cam_pos = np.asarray(scene.camera_position)
    look = np.asarray(scene.camera_look_at)
    assert cam_pos[2] > 1.0 and look[2] == 0.0 and np.allclose(cam_pos[:2], look[:2])
    cam = scene.server.initial_camera
    assert np.allclose(cam.up, (0.0, 1.0, 0.0))
    half = cam.fov / 2
    pts = np.vstack((scene.workspace_p, [[scene.bbox.x_min, -0.95]]))
    ang_y = np.arctan2(np.abs(pts[:, 1] - look[1]), cam_pos[2])
    ang_x = np.arctan2(np.abs(pts[:, 0] - look[0]), cam_pos[2])
    assert float(ang_y.max()) < half
    assert float(ang_x.max()) < half * 1.6  # a 16:10 viewport


def test_status_badge_colours(scene: ArmScene) -> None:
    for state in ("running", "paused", "holding", "estopped", "fault"):
        scene.set_status(state)
        assert tuple(scene.nodes[NODES["status_lamp"]].color) == STATE_COLOURS[state]
        assert scene.nodes[NODES["status_label"]].text.startswith(state.upper())
    scene.set_status("running", online=False)
    assert scene.state == "offline"
    scene.set_error(None)
    assert scene.nodes[NODES["error"]].visible is False
    assert scene.nodes[NODES["error"]].text  # never an empty label text


def test_state_codes_match_the_controller() -> None:
    from controller.link.telemetry import STATE_CODES

    assert {name: i for i, name in enumerate(STATE_NAMES)} == STATE_CODES
    assert state_name(2.0) == "running" and state_name(float("nan")) is None
    assert state_name(99) is None


def test_segment_helpers() -> None:
    seg = polyline_segments([[0, 0], [1, 0], [float("nan"), 0], [2, 0]])
    assert seg.shape == (1, 2, 3) and seg.dtype == np.float32  # NaN breaks the line
    assert polyline_segments([[0, 0]]).shape == (1, 2, 3)
    arc = arc_segments(1.0, 0.0, math.pi / 2)
    assert np.allclose(np.linalg.norm(arc[:-2, :, :2], axis=-1), 1.0, atol=1e-6)
