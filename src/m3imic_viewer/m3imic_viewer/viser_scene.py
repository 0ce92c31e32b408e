"""The G1 (and its ghost) in a viser scene: meshes sent once, then only body frames move.

Each body of the MJCF is a viser frame (``/robot/<body>``, ``/ghost/<body>``)
holding that body's visual meshes in the body frame
(:meth:`m3imic_core.kinematic_pose.KinematicG1.visual_meshes`); a frame
update is one pose per body, whatever the mesh size. The ghost is the same
meshes, light blue and translucent, hidden while there is no robot
reference. End-effector targets are five axis frames; a human reference is an orange stick figure
(line segments, re-sent when it moves: 21 bones).
"""

from __future__ import annotations

import numpy as np

from m3imic_core.kinematic_pose import BodyMesh

from .view_state import Pose

GHOST_COLOR = (70, 140, 255)
GHOST_OPACITY = 0.4
EE_TARGETS = 5
SKELETON_COLOR = (255, 140, 40)


class RobotScene:
    """Robot, ghost and end-effector targets as viser scene nodes (``server``: a ``viser.ViserServer``)."""

    def __init__(self, server, meshes: list[BodyMesh], body_names: list[str]) -> None:
        self.server = server
        sc = server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/ground", width=20.0, height=20.0, cell_size=0.5, position=(0.0, 0.0, 0.0))
        self.frames: dict[str, dict[str, object]] = {"robot": {}, "ghost": {}}
        for root in ("robot", "ghost"):
            for b in body_names:
                self.frames[root][b] = sc.add_frame(f"/{root}/{b}", show_axes=False)
            for i, m in enumerate(meshes):
                color = tuple(int(255 * c) for c in m.rgba[:3]) if root == "robot" else GHOST_COLOR
                sc.add_mesh_simple(
                    f"/{root}/{m.body}/mesh{i}",
                    m.vertices,
                    m.faces,
                    color=color,
                    opacity=None if root == "robot" else GHOST_OPACITY,
                    cast_shadow=root == "robot",
                    receive_shadow=root == "robot",
                )
        self.targets = [
            sc.add_frame(f"/ee_target/{k}", axes_length=0.12, axes_radius=0.008, visible=False)
            for k in range(EE_TARGETS)
        ]
        self._ghost_visible = True
        self.set_ghost_visible(False)
        self._skeleton = None  # the scene node of the human reference's stick figure

    def set_skeleton(self, segments: np.ndarray | None) -> None:
        """The human reference's bones, (bones, 2, 3) world points; None hides it."""
        if segments is None:
            if self._skeleton is not None:
                self._skeleton.visible = False
            return
        self._skeleton = self.server.scene.add_line_segments(
            "/human_skeleton", np.asarray(segments, np.float32), SKELETON_COLOR, line_width=5.0
        )

    def set_pose(self, root: str, pose: Pose) -> None:
        frames = self.frames[root]
        for name, p, q in zip(pose.body_names, pose.pos, pose.quat_wxyz):
            f = frames[name]
            f.position = np.asarray(p, float)
            f.wxyz = np.asarray(q, float)

    def set_ghost_visible(self, visible: bool) -> None:
        if visible != self._ghost_visible:
            for f in self.frames["ghost"].values():
                f.visible = visible
            self._ghost_visible = visible

    def set_targets(self, targets: tuple[np.ndarray, np.ndarray] | None) -> None:
        for k, f in enumerate(self.targets):
            if targets is None or k >= len(targets[0]):
                f.visible = False
                continue
            f.position, f.wxyz, f.visible = targets[0][k], targets[1][k], True
