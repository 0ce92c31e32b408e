# One frame of a human-modality reference (SMPL-X body pose).
# Used only inside m3imic_msgs/HumanPoseReference.

# 21 SMPL-X body joint rotations, each relative to its parent joint, as
# axis-angle rotation vectors [rad] (direction = axis, norm = angle), exactly
# the AMASS `pose_body` layout (no root, no hands, no shape). One entry per
# parent HumanPoseReference.joint_names, in that order.
geometry_msgs/Vector3[] body_pose

# Global orientation of the SMPL-X root (pelvis) joint in the world frame
# (Z up), unit quaternion (x, y, z, w): AMASS `root_orient` (axis-angle,
# AMASS files are Z-up) as a quaternion. An upright subject has about 90 deg
# about +x here (x = 0.7071, w = 0.7071), since the SMPL-X body is Y-up.
geometry_msgs/Quaternion root_orientation

# Reference root (pelvis) velocity in the world frame (Z up): linear [m/s]
# and angular [rad/s], as the source estimates it (clips: central finite
# differences at 50 fps; a live rig: differences of its root samples). What
# a policy trained with the reference root motion sees of how fast the
# reference travels and turns. All zero: the reference stands still.
geometry_msgs/Twist root_velocity
