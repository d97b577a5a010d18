"""Publish the exo4 model on /tf: robot_state_publisher with the installed URDF.

    ros2 launch exo4_description display.launch.py [namespace:=exo4] [use_sim_time:=false]

robot_state_publisher runs in the robot's namespace, so it reads the `joint_states`
that drive_io publishes there (exo4_description.topics) and broadcasts the frames
base, sigma_1 ... upper_arm_support, lower_arm_support.  Add rviz2 yourself
(Fixed Frame `base`); no joint_state_publisher is started, the rig (or the plant
simulator) provides the joint states.  Needs `launch`, `launch_ros` and
`robot_state_publisher` from ROS 2 Jazzy (apt), which the PyPI wheels lack.
"""

from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    """robot_state_publisher with robot_description = urdf/exo4.urdf of the install."""
    urdf = Path(get_package_share_directory("exo4_description")) / "urdf" / "exo4.urdf"
    # The URDF is generated from config/rig.yaml (generate_urdf); a test keeps them equal.
    robot_description = urdf.read_text(encoding="utf-8")
    namespace = LaunchConfiguration("namespace")
    use_sim_time = LaunchConfiguration("use_sim_time")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="exo4",
                              description="robot namespace (the topic contract's default)"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="true with the lockstep plant simulator (/clock)"),
        Node(
            package="robot_state_publisher",
            executable="robot_state_publisher",
            namespace=namespace,
            output="screen",
            parameters=[{
                "robot_description": ParameterValue(robot_description, value_type=str),
                "use_sim_time": ParameterValue(use_sim_time, value_type=bool),
            }],
        ),
    ])
