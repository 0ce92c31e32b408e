# One frame of a robot-modality reference (G1 joint angles + root pose).
# Used only inside m3imic_msgs/RobotReference.

# Reference joint positions [rad], one per entry of the parent
# RobotReference.joint_names, in that order.
float64[] positions

# Reference root (pelvis) pose in the reference's world frame (Z up).
#   position    [m]  used for alignment / evaluation only (the policy never sees it)
#   orientation unit quaternion (x, y, z, w); this is what the policy tracks
geometry_msgs/Pose root_pose

# Reference root (pelvis) velocity in the world frame (Z up): linear [m/s]
# and angular [rad/s], as the source estimates it (clips: central finite
# differences at 50 fps; a live rig: differences of its root samples). What
# a policy trained with the reference root motion sees of how fast the
# reference travels and turns. All zero: the reference stands still.
geometry_msgs/Twist root_velocity
