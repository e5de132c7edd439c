"""The arm scene of one robot, built from its config (:class:`controller.model.RobotModel`).

Frames (docs/viz.md, docs/conventions.md): viser's world IS the robot's sagittal frame, metres:
origin on the shoulder axis, **x forward, y up**, z = x × y; the scene's up direction is set to
+y (``scene.set_up_direction("+y")``), so no coordinate mapping is needed and the camera
controls orbit about y. The default camera sits on +z looking down -z with +y up, so the arm is
seen as in docs/conventions.md: x to the right of the screen, y up, counter-clockwise angles
positive. Joints rotate about +z: the shoulder frame by q1 (absolute), the elbow frame by q2
(relative to the upper arm). Depth layers (z): robot links at 0, joint-limit arcs just in front
(+0.03), the patient's arm behind (-0.16), the workspace and the paths in the plane z = 0.

Label texts are never empty (a label without text is hidden through ``visible`` instead).

Node names (stable, tested): :data:`backend.viz.style.NODES`; handles in :attr:`ArmScene.nodes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from backend.viz.geometry import (
    ALONG_X,
    EMPTY_SEGMENTS,
    arc_segments,
    deg_text,
    polyline_segments,
    reach_pose,
    rot_z,
    show,
)
from backend.viz.style import (
    ARC_Z,
    ELBOW_ARC_R,
    FLOOR_Y,
    FRAME_RGB,
    GHOST,
    HANDLE,
    HANDLE_LEN,
    HANDLE_R,
    JOINT_R,
    LINK_R,
    MACHINE_LIMIT,
    NODES,
    PATIENT_RGB,
    PATIENT_Z,
    REFERENCE,
    ROBOT_JOINT,
    ROBOT_LINK,
    ROD_X,
    ROD_Z,
    ROM_ARC_R_FACTOR,
    ROM_LIMIT,
    SHOULDER_ARC_R,
    STATE_COLOURS,
    TARGET,
    TRAIL,
    WS_MACHINE,
    WS_PATIENT,
    Rgb,
)
from controller.kinematics.planar import fk_batch
from controller.kinematics.workspace import sample_workspace, workspace_bbox, workspace_boundary
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope

LAYER_ROOTS = ("/workspace", "/limits", "/rom", "/session", "/status")

__all__ = ["LAYER_ROOTS", "ArmScene", "ArmView", "PatientArm"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PatientArm:
    """What the scene draws of a patient: segment lengths (m) and range of motion (rad).
    No name: the view never shows who the patient is."""

    upper_arm_length: float
    forearm_length: float
    envelope: PatientEnvelope


class ArmView:
    """One two-link arm under ``prefix``: ``{prefix}/shoulder`` rotated by q1 about z,
    ``{prefix}/shoulder/elbow`` at (l1, 0, 0) rotated by q2, links as cylinders along local x,
    joints as cylinders along z; optionally a handle at (l2, 0, 0) of the elbow frame."""

    def __init__(
        self,
        scene: Any,
        prefix: str,
        l1: float,
        l2: float,
        *,
        z: float = 0.0,
        link_rgb: Rgb = ROBOT_LINK,
        joint_rgb: Rgb = ROBOT_JOINT,
        opacity: float | None = None,
        link_r: float = LINK_R,
        handle: bool = True,
        labels: bool = False,
    ) -> None:
        self.prefix, self.l1, self.l2 = prefix, l1, l2
        self.q: tuple[float, float] = (0.0, 0.0)
        self.nodes: dict[str, Any] = {}
        s = scene
        sh, el = f"{prefix}/shoulder", f"{prefix}/shoulder/elbow"
        self.shoulder = s.add_frame(sh, show_axes=False, position=(0.0, 0.0, z))
        self.elbow = s.add_frame(el, show_axes=False, position=(l1, 0.0, 0.0))
        jr = link_r * JOINT_R / LINK_R
        kw: dict[str, Any] = {"opacity": opacity}
        for frame, length in ((sh, l1), (el, l2)):
            self.nodes[f"{frame}/joint"] = s.add_cylinder(
                f"{frame}/joint", radius=jr, height=2.6 * link_r, color=joint_rgb, **kw
            )
            self.nodes[f"{frame}/link"] = s.add_cylinder(
                f"{frame}/link",
                radius=link_r,
                height=length,
                color=link_rgb,
                wxyz=ALONG_X,
                position=(length / 2, 0.0, 0.0),
                **kw,
            )
        if handle:
            self.nodes[f"{el}/handle"] = s.add_cylinder(
                f"{el}/handle",
                radius=HANDLE_R,
                height=HANDLE_LEN,
                color=HANDLE,
                position=(l2, 0.0, HANDLE_LEN / 2 - 0.02),
                **kw,
            )
        if labels:
            for name, frame, pos in (
                ("shoulder", sh, (0.0, -0.045, 0.05)),
                ("elbow", el, (0.0, -0.04, 0.05)),
                ("handle", el, (l2, -0.04, 0.05)),
            ):
                self.nodes[f"{frame}/label_{name}"] = s.add_label(
                    f"{frame}/label_{name}", name, position=pos, font_screen_scale=0.75
                )
        self.nodes[sh], self.nodes[el] = self.shoulder, self.elbow

    def set_q(self, q1: float, q2: float) -> None:
        """Pose the arm: q1 absolute shoulder angle, q2 relative elbow angle, rad."""
        if not (math.isfinite(q1) and math.isfinite(q2)):
            return
        self.q = (q1, q2)
        self.shoulder.wxyz = rot_z(q1)
        self.elbow.wxyz = rot_z(q2)

    def handle_xy(self) -> tuple[float, float]:
        """The handle (forearm tip) in the sagittal plane, m."""
        q1, q2 = self.q
        p = fk_batch(np.array([[q1, q2]]), self.l1, self.l2)[0]
        return float(p[0]), float(p[1])


class ArmScene:
    """Everything drawn for one robot on one viser server (see the module doc)."""

    def __init__(self, server: viser.ViserServer, model: RobotModel, *, title: str = "") -> None:
        self.server, self.model, self.title = server, model, title
        self.scene = server.scene
        self.nodes: dict[str, Any] = {}
        self.patient: PatientArm | None = None
        self.patient_view: ArmView | None = None
        self.state: str = "unknown"
        self.status_text = self.error_text = ""
        self.panel: Any = None  # a GUI markdown handle mirroring the badge and the error
        self.layers = {"workspace": True, "limits": True, "rom": True, "session": True,
                       "patient": True}  # fmt: skip
        self.bbox = workspace_bbox(model)
        self.live: ArmView
        self.ghost: ArmView

    # --- build -------------------------------------------------------------------------------

    def build(self, workspace_step: float = math.radians(5.0)) -> None:
        """Add every static node (base, rod, arm, limits, workspace, session layer, status,
        ghost arm) and set the camera. Call once."""
        s, m = self.scene, self.model
        s.set_up_direction("+y")
        s.configure_default_lights()
        for root in LAYER_ROOTS:  # group roots first: hiding a parent hides its subtree
            self.nodes[root] = s.add_frame(root, show_axes=False)
        self.server.gui.configure_theme(
            show_logo=False, show_share_button=False, control_width="medium", dark_mode=False
        )
        add = self.nodes.__setitem__
        add(NODES["base"], s.add_box(
            NODES["base"], color=FRAME_RGB, dimensions=(0.36, 0.03, 0.30),
            position=(ROD_X, FLOOR_Y + 0.015, ROD_Z),
        ))  # fmt: skip
        add(NODES["rod"], s.add_cylinder(
            NODES["rod"], radius=0.02, height=-FLOOR_Y, color=FRAME_RGB,
            wxyz=(math.cos(-math.pi / 4), math.sin(-math.pi / 4), 0.0, 0.0),  # z -> +y
            position=(ROD_X, FLOOR_Y / 2, ROD_Z),
        ))  # fmt: skip
        add(NODES["bracket"], s.add_box(
            NODES["bracket"], color=FRAME_RGB, dimensions=(-ROD_X, 0.04, 0.03),
            position=(ROD_X / 2, 0.0, ROD_Z),
        ))  # fmt: skip
        self.live = ArmView(s, "/robot/arm", m.l1, m.l2, labels=True)
        self.nodes.update(self.live.nodes)
        self._limits()
        self._workspace(workspace_step)
        self._session_layer()
        self._status()
        self.ghost_root = s.add_frame(NODES["ghost"], show_axes=False, visible=False)
        self.nodes[NODES["ghost"]] = self.ghost_root
        self.ghost = ArmView(
            s, "/playback/arm", m.l1, m.l2, z=0.012, link_rgb=GHOST, joint_rgb=GHOST,
            opacity=0.55, link_r=0.8 * LINK_R,
        )  # fmt: skip
        self.nodes.update(self.ghost.nodes)
        self._ghost_layer()
        self.set_pose(-math.pi / 2, 0.0)  # hanging, until the robot reports
        self.set_status("unknown", online=False)
        self._camera()

    def _camera(self, fov: float = math.radians(45.0)) -> None:
        """Frame the workspace and the base, seen from +z (x right, y up)."""
        b = self.bbox
        x0, x1 = min(b.x_min, ROD_X - 0.2), b.x_max + 0.05
        y0, y1 = FLOOR_Y, b.y_max + 0.05
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        half = max((y1 - y0) / 2, (x1 - x0) / 2 / 1.6) * 1.08  # fits a 16:10 view
        dist = half / math.tan(fov / 2)
        cam = self.server.initial_camera
        cam.fov = fov
        cam.look_at = (cx, cy, 0.0)
        cam.position = (cx, cy, dist)
        cam.up = (0.0, 1.0, 0.0)
        self.camera_position = (cx, cy, dist)
        self.camera_look_at = (cx, cy, 0.0)

    def _limits(self) -> None:
        s, m = self.scene, self.model
        sh, el = m.shoulder, m.elbow
        self.nodes[NODES["shoulder_limits"]] = s.add_line_segments(
            NODES["shoulder_limits"], arc_segments(SHOULDER_ARC_R, sh.lower, sh.upper, ARC_Z),
            MACHINE_LIMIT, thickness=0.006,
        )  # fmt: skip
        # The elbow angle is relative to the upper arm: its arc lives in the shoulder frame,
        # centred on the elbow, and turns with the upper arm.
        self.nodes[NODES["elbow_limits"]] = s.add_line_segments(
            NODES["elbow_limits"], arc_segments(ELBOW_ARC_R, el.lower, el.upper, ARC_Z),
            MACHINE_LIMIT, thickness=0.005, position=(m.l1, 0.0, 0.0),
        )  # fmt: skip
        for name, r, a, origin in (
            ("sh_lo", SHOULDER_ARC_R, sh.lower, "/limits"),
            ("sh_hi", SHOULDER_ARC_R, sh.upper, "/limits"),
            ("el_lo", ELBOW_ARC_R, el.lower, NODES["elbow_limits"]),
            ("el_hi", ELBOW_ARC_R, el.upper, NODES["elbow_limits"]),
        ):
            path = f"{origin}/{name}"
            at = (1.35 * r * math.cos(a), 1.35 * r * math.sin(a), ARC_Z)
            self.nodes[path] = s.add_label(
                path, deg_text(a), position=at, font_screen_scale=0.65, anchor="center-center"
            )

    def _workspace(self, step: float) -> None:
        s, m = self.scene, self.model
        q, p = sample_workspace(m, step)
        self.workspace_q, self.workspace_p = q, p
        pts = np.column_stack((p, np.full(p.shape[0], -0.002))).astype(np.float32)
        self.nodes[NODES["workspace"]] = s.add_point_cloud(
            NODES["workspace"], pts, WS_MACHINE, point_size=0.007, point_shape="circle",
            precision="float32",
        )  # fmt: skip
        self.nodes[NODES["workspace_boundary"]] = s.add_line_segments(
            NODES["workspace_boundary"], polyline_segments(workspace_boundary(m, step), -0.002),
            WS_MACHINE, thickness=0.003,
        )  # fmt: skip

    def _session_layer(self) -> None:
        s = self.scene
        self.nodes[NODES["reference"]] = s.add_line_segments(
            NODES["reference"], EMPTY_SEGMENTS, REFERENCE, thickness=0.006, visible=False
        )
        self.nodes[NODES["trail"]] = s.add_line_segments(
            NODES["trail"], EMPTY_SEGMENTS, TRAIL, thickness=0.008, visible=False
        )
        self.nodes[NODES["target"]] = s.add_icosphere(
            NODES["target"], radius=0.022, color=TARGET, visible=False
        )
        self.nodes[NODES["error"]] = s.add_label(
            NODES["error"], "tracking error", font_screen_scale=0.9, visible=False,
            position=(self.bbox.x_min, self.bbox.y_max - 0.08, 0.05),
        )  # fmt: skip

    def _status(self) -> None:
        s, b = self.scene, self.bbox
        pos = (b.x_min, b.y_max, 0.05)
        self.nodes[NODES["status_lamp"]] = s.add_icosphere(
            NODES["status_lamp"], radius=0.03, color=STATE_COLOURS["unknown"],
            position=(pos[0] - 0.05, pos[1] - 0.015, pos[2]),
        )  # fmt: skip
        self.nodes[NODES["status_label"]] = s.add_label(
            NODES["status_label"], "UNKNOWN", position=pos, font_screen_scale=1.1,
            anchor="center-left",
        )  # fmt: skip

    def _ghost_layer(self) -> None:
        s = self.scene
        self.nodes[NODES["ghost_path"]] = s.add_line_segments(
            NODES["ghost_path"], EMPTY_SEGMENTS, GHOST, thickness=0.005
        )
        self.nodes[NODES["ghost_trail"]] = s.add_line_segments(
            NODES["ghost_trail"], EMPTY_SEGMENTS, TRAIL, thickness=0.006
        )
        self.nodes[NODES["ghost_target"]] = s.add_icosphere(
            NODES["ghost_target"], radius=0.018, color=GHOST
        )
        self.nodes[NODES["ghost_label"]] = s.add_label(
            NODES["ghost_label"], "playback", position=(self.bbox.x_min, self.bbox.y_min, 0.05),
            font_screen_scale=0.9,
        )  # fmt: skip

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide a layer: ``workspace``, ``limits``, ``rom`` (patient ROM arcs and
        workspace part), ``session`` (reference, target, trail, error) or ``patient``."""
        if layer not in self.layers:
            raise ValueError(f"layer must be one of {sorted(self.layers)}, got {layer!r}")
        self.layers[layer] = visible
        self._apply_layers()

    def _apply_layers(self) -> None:
        groups = {
            "workspace": ("/workspace",),
            "limits": ("/limits", NODES["elbow_limits"]),
            "rom": ("/rom", NODES["elbow_rom"], NODES["workspace_rom"]),
            "session": ("/session",),
            "patient": (NODES["patient"],),
        }
        for layer, names in groups.items():
            for name in names:
                node = self.nodes.get(name)
                if node is not None:
                    node.visible = self.layers[layer]

    # --- live updates --------------------------------------------------------------------------

    def set_pose(self, q1: float, q2: float) -> None:
        """The robot's measured joint angles, rad. The patient's arm follows: shoulder on the
        robot's shoulder axis, hand on the handle (:func:`reach_pose` with its own lengths)."""
        self.live.set_q(q1, q2)
        view = self.patient_view
        if view is not None:
            view.set_q(*reach_pose(*self.live.handle_xy(), view.l1, view.l2))

    def set_target(self, p: tuple[float, float] | None) -> None:
        """The moving target (the reference's handle position, m) or None to hide it."""
        node = self.nodes[NODES["target"]]
        if p is None or not all(math.isfinite(v) for v in p):
            show(node, False)
            return
        node.position = (p[0], p[1], 0.0)
        show(node, True)

    def set_trail(self, p: FloatArray | None) -> None:
        """The actual handle trail (N, 2) m (oldest first), or None to hide it."""
        node = self.nodes[NODES["trail"]]
        if p is None or len(p) < 2:
            show(node, False)
            return
        node.points = polyline_segments(p, 0.004)
        show(node, True)

    def set_reference(self, p: FloatArray | None) -> None:
        """The session's reference path (M, 2) m, or None to hide it."""
        node = self.nodes[NODES["reference"]]
        if p is None or len(p) < 2:
            show(node, False)
            return
        node.points = polyline_segments(p, 0.002)
        show(node, True)

    def set_error(self, text: str | None) -> None:
        """The tracking error text (3D label and panel), None to hide it."""
        node = self.nodes[NODES["error"]]
        if text and text != node.text:  # never an empty label text (see the note on labels)
            node.text = text
        show(node, bool(text))
        self.error_text = text or ""
        self.refresh_panel()

    def set_status(
        self,
        state: str | None,
        *,
        online: bool = True,
        detail: str = "",
    ) -> None:
        """Badge of the safety state: lamp colour + text (``offline`` when the link is down)."""
        shown = (state or "unknown") if online else "offline"
        self.state = shown
        self.nodes[NODES["status_lamp"]].color = STATE_COLOURS.get(shown, STATE_COLOURS["unknown"])
        text = shown.upper() + (f" · {detail}" if detail else "")
        self.nodes[NODES["status_label"]].text = text
        self.status_text = text
        self.refresh_panel()

    def refresh_panel(self) -> None:
        """Mirror the badge and the error text into :attr:`panel` (a GUI markdown)."""
        if self.panel is not None:
            lines = [f"**{self.status_text}**"] + ([self.error_text] if self.error_text else [])
            self.panel.content = "  \n".join(lines)

    # --- patient -------------------------------------------------------------------------------

    def set_patient(self, patient: PatientArm | None) -> None:
        """Draw the patient's arm (following the robot's angles), ROM arcs and the part of the
        workspace inside the ROM; None removes them. Idempotent for the same patient."""
        if patient == self.patient:
            return
        s, m = self.scene, self.model
        for name in (NODES["patient"], NODES["shoulder_rom"], NODES["elbow_rom"],
                     NODES["workspace_rom"]):  # fmt: skip
            if name in self.nodes:
                s.remove_by_name(name)
                self.nodes = {k: v for k, v in self.nodes.items() if not k.startswith(name)}
        self.patient, self.patient_view = patient, None
        if patient is None:
            return
        env = patient.envelope
        self.nodes[NODES["patient"]] = s.add_frame(NODES["patient"], show_axes=False)
        view = ArmView(
            s, "/patient/arm", patient.upper_arm_length, patient.forearm_length, z=PATIENT_Z,
            link_rgb=PATIENT_RGB, joint_rgb=PATIENT_RGB, opacity=0.6, link_r=0.032, handle=False,
        )  # fmt: skip
        self.nodes.update(view.nodes)
        # torso (translucent): the patient faces +x
        self.nodes["/patient/torso"] = s.add_box(
            "/patient/torso", color=PATIENT_RGB, dimensions=(0.22, 0.52, 0.10), opacity=0.25,
            position=(-0.07, -0.27, PATIENT_Z - 0.12),
        )  # fmt: skip
        r_sh, r_el = ROM_ARC_R_FACTOR * SHOULDER_ARC_R, ROM_ARC_R_FACTOR * ELBOW_ARC_R
        self.nodes[NODES["shoulder_rom"]] = s.add_line_segments(
            NODES["shoulder_rom"], arc_segments(r_sh, env.shoulder_min, env.shoulder_max, ARC_Z),
            ROM_LIMIT, thickness=0.006,
        )  # fmt: skip
        self.nodes[NODES["elbow_rom"]] = s.add_line_segments(
            NODES["elbow_rom"], arc_segments(r_el, env.elbow_min, env.elbow_max, ARC_Z),
            ROM_LIMIT, thickness=0.005, position=(m.l1, 0.0, 0.0),
        )  # fmt: skip
        for name, r, a, origin in (
            ("lo", r_sh, env.shoulder_min, NODES["shoulder_rom"]),
            ("hi", r_sh, env.shoulder_max, NODES["shoulder_rom"]),
            ("lo", r_el, env.elbow_min, NODES["elbow_rom"]),
            ("hi", r_el, env.elbow_max, NODES["elbow_rom"]),
        ):
            path = f"{origin}/{name}"
            self.nodes[path] = s.add_label(
                path, "ROM " + deg_text(a), anchor="center-center", font_screen_scale=0.6,
                position=(0.62 * r * math.cos(a), 0.62 * r * math.sin(a), ARC_Z),
            )  # fmt: skip
        inside = self.rom_mask(env)
        if bool(inside.any()):
            p = self.workspace_p[inside]
            pts = np.column_stack((p, np.full(p.shape[0], -0.001))).astype(np.float32)
            self.nodes[NODES["workspace_rom"]] = s.add_point_cloud(
                NODES["workspace_rom"], pts, WS_PATIENT, point_size=0.008, point_shape="circle",
                precision="float32",
            )  # fmt: skip
        self.patient_view = view
        view.set_q(*self.live.q)
        self._apply_layers()

    def rom_mask(self, env: PatientEnvelope) -> npt.NDArray[np.bool_]:
        """Which workspace grid points (:attr:`workspace_q`) lie inside the patient's ROM."""
        q = self.workspace_q
        eps = 1e-9
        return np.asarray(
            (q[:, 0] >= env.shoulder_min - eps)
            & (q[:, 0] <= env.shoulder_max + eps)
            & (q[:, 1] >= env.elbow_min - eps)
            & (q[:, 1] <= env.elbow_max + eps)
        )

    # --- ghost (preview / replay) ----------------------------------------------------------------

    def ghost_visible(self, visible: bool) -> None:
        """Show or hide the whole playback layer (its root frame hides the subtree)."""
        self.ghost_root.visible = visible

    def ghost_path(self, p: FloatArray | None) -> None:
        self.nodes[NODES["ghost_path"]].points = (
            EMPTY_SEGMENTS if p is None else polyline_segments(p, 0.006)
        )

    def ghost_trail(self, p: FloatArray | None) -> None:
        self.nodes[NODES["ghost_trail"]].points = (
            EMPTY_SEGMENTS if p is None else polyline_segments(p, 0.008)
        )

    def ghost_target(self, p: tuple[float, float] | None) -> None:
        node = self.nodes[NODES["ghost_target"]]
        if p is not None and all(math.isfinite(v) for v in p):
            node.position = (p[0], p[1], 0.01)

    def ghost_label(self, text: str) -> None:
        self.nodes[NODES["ghost_label"]].text = text or "playback"
