# One frame of an end-effector-modality reference.
# Used only inside m3imic_msgs/EndEffectorReference.

# Pose of each link of the parent EndEffectorReference.link_names, in that
# order, expressed in the reference root (pelvis) frame:
#   position    [m]
#   orientation unit quaternion (x, y, z, w)
geometry_msgs/Pose[] poses

# Reference root (pelvis) orientation in the world frame (Z up), unit
# quaternion (x, y, z, w).
geometry_msgs/Quaternion root_orientation

# Reference root (pelvis) velocity in the world frame (Z up): linear [m/s]
# and angular [rad/s], as the source estimates it (clips: central finite
# differences at 50 fps; a live rig: differences of its root samples). What
# a policy trained with the reference root motion sees of how fast the
# reference travels and turns. All zero: the reference stands still.
geometry_msgs/Twist root_velocity
