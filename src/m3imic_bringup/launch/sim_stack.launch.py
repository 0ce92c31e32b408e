"""The whole simulated stack: sim node, one reference node of the chosen modality, policy node.

    ros2 launch m3imic_bringup sim_stack.launch.py modality:=ee policy:=/path/policy.safetensors

Arguments: modality (robot | human | ee), policy ('' = the shipped default),
use_sim_time (true: everything runs on the simulator's /clock), clock_mode
(realtime | lockstep), hold_base (weld the pelvis, for untrained policies),
params_file (policy_node parameters, default config/params.yaml).
Written against the ROS 2 Jazzy launch API (launch, launch_ros); this
workspace's pip install has no `ros2 launch`, so tests start the same
executables directly.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import EqualsSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

#: reference node per modality (package m3imic_reference)
REFERENCE_NODES = {"robot": "joint_replay_node", "human": "smplx_node", "ee": "mocap_ee_node"}


def generate_launch_description() -> LaunchDescription:
    modality = LaunchConfiguration("modality")
    use_sim_time = LaunchConfiguration("use_sim_time")
    args = [
        DeclareLaunchArgument("modality", default_value="robot", choices=list(REFERENCE_NODES)),
        DeclareLaunchArgument(
            "policy", default_value="", description="policy artifact; '' = m3imic_core default"
        ),
        DeclareLaunchArgument("use_sim_time", default_value="true", choices=["true", "false"]),
        DeclareLaunchArgument(
            "clock_mode", default_value="realtime", choices=["realtime", "lockstep"]
        ),
        DeclareLaunchArgument("hold_base", default_value="false", choices=["true", "false"]),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution(
                [FindPackageShare("m3imic_controller"), "config", "params.yaml"]
            ),
        ),
    ]
    sim = Node(
        package="m3imic_sim",
        executable="sim_node",
        name="sim_node",
        output="screen",
        parameters=[
            {
                "clock_mode": LaunchConfiguration("clock_mode"),
                "hold_base": LaunchConfiguration("hold_base"),
                "use_sim_time": False,
            }
        ],  # the sim publishes /clock; it does not follow it
    )
    references = [
        Node(
            package="m3imic_reference",
            executable=exe,
            name=exe,
            output="screen",
            parameters=[{"use_sim_time": use_sim_time}],
            condition=IfCondition(EqualsSubstitution(modality, m)),
        )
        for m, exe in REFERENCE_NODES.items()
    ]
    policy = Node(
        package="m3imic_controller",
        executable="policy_node",
        name="policy_node",
        output="screen",
        parameters=[
            LaunchConfiguration("params_file"),
            {
                "policy": LaunchConfiguration("policy"),
                "modality": modality,
                "use_sim_time": use_sim_time,
            },
        ],
    )
    return LaunchDescription([*args, sim, *references, policy])
