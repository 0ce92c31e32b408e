"""smplx_node: SMPL-X body motion (AMASS-format .npz) -> /reference/human (human modality).

Windows of 10 frames 0.04 s apart: the 21 parent-relative body joint
rotations (axis-angle), the root orientation, heading-aligned to the robot,
and the root velocity (the human's ``trans`` differenced, scaled to the G1 by
``root_velocity_scale``). Files at any capture rate are resampled to 50 fps
with slerp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from m3imic_msgs.msg import HumanPoseReference
from m3imic_reference import amass, windows
from m3imic_reference.alignment import SMPLX_FORWARD
from m3imic_reference.node_common import FILE_ERRORS, ClipPlayerNode, declare
from m3imic_ros.node_main import run_node
from m3imic_ros.references import encode_reference


class SmplxNode(ClipPlayerNode):
    source_label = "human"
    forward_axis = SMPLX_FORWARD

    def __init__(self) -> None:
        super().__init__("smplx_node")
        self.up_axis = declare(
            self, "up_axis", "z", "world up axis of the files (AMASS: z)", choices=("z", "y")
        )
        self.root_velocity_scale = declare(
            self,
            "root_velocity_scale",
            amass.G1_TO_HUMAN_LEG_RATIO,
            "factor from the human's pelvis velocity to the G1's: the leg-length ratio, as the "
            "retargeting scales the path (default: the G1's legs over a mean adult's)",
            float_range=(0.1, 2.0),
        )
        self.setup_player(
            "",
            "/reference/human",
            HumanPoseReference,
            "AMASS-format SMPL-X .npz (pose_body, root_orient, trans, mocap_frame_rate)",
        )

    def load_file(self, path: Path) -> amass.SmplxMotion:
        m = amass.load_resampled(path, fps=windows.STREAM_FPS, up_axis=self.up_axis)
        # Precompute what the message carries: axis-angle once, not per tick.
        m.pose_body_aa = m.pose_body()
        return m

    def root_of(self, m: amass.SmplxMotion) -> tuple[np.ndarray, np.ndarray]:
        return m.trans, m.root_quat

    def build_message(self, cursors, stamp_msg, frame_index) -> HumanPoseReference:
        pb = np.stack([self.items[c.clip].pose_body_aa[c.frame] for c in cursors])
        root = np.stack([self.timeline.root_pose(c)[1] for c in cursors])
        return encode_reference(
            "human",
            stamp_msg,
            frame_index,
            frame_id=self.frame_id,
            pose_body=pb,
            root_quat=root,
            **self.root_velocities(cursors),
        )


def main(args=None) -> int:
    return run_node(SmplxNode, "smplx_node", refused=FILE_ERRORS, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
