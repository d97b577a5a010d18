"""The exo4 graph on the real rig: `ros2 launch exo4_drivers rig.launch.py` (ROS 2 Jazzy).

drive_io with the hardware backend (`backend:=daq`, a PLACEHOLDER that refuses to start
until a data-acquisition backend is implemented, see exo4_drivers/README.md), the
drives disabled at start (call `ros2 service call /exo4/drive_io/enable
std_srvs/srv/Trigger` once the operator is ready), a 10 ms stale-sample trip, and the
current loop running inside drive_io's thread (`controller: current_loop`: read, law,
write in one callback; the hosted node keeps the name current_loop, its parameters from
control.yaml and its services; docs/realtime_loop.md); support_sensing; the planner;
and trial_recorder when record:=true.  drive_io gets no `name=`: a `__node` remap would
rename every node of its process, the hosted current_loop too.  Free-running on the wall
clock (no /clock on the rig).  `launch` and `launch_ros` are not in this repository's
PyPI wheels, so the file is only compiled by the tests here.

    ros2 launch exo4_drivers rig.launch.py namespace:=/exo4 record:=true bag:=/data/run1
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration("namespace")
    drivers_yaml = PathJoinSubstitution([FindPackageShare("exo4_drivers"), "config",
                                         "drivers.yaml"])
    control_yaml = PathJoinSubstitution([FindPackageShare("exo4_control"), "config",
                                         "control.yaml"])
    args = [
        DeclareLaunchArgument("namespace", default_value="/exo4", description="robot namespace"),
        DeclareLaunchArgument("backend", default_value="daq",
                              description="drive_io backend: daq (rig I/O, placeholder) | topic"),
        DeclareLaunchArgument("record", default_value="false",
                              description="start trial_recorder"),
        DeclareLaunchArgument("bag", default_value="", description="bag directory to create"),
    ]
    rig_drive = {
        "backend": LaunchConfiguration("backend"),
        "auto_enable": False,        # the operator enables the drives (~/enable)
        "sample_timeout": 0.01,      # s: 10 periods without a raw sample -> sensor_stale
        "command_timeout": 0.05,     # s: free-running, a sample waits at most 50 ms
        "controller": "current_loop",  # the law in drive_io's thread (the rig's layout)
    }
    return LaunchDescription(args + [
        Node(package="exo4_drivers", executable="drive_io",
             namespace=namespace, output="screen",
             parameters=[drivers_yaml, control_yaml, rig_drive]),
        Node(package="exo4_drivers", executable="support_sensing", name="support_sensing",
             namespace=namespace, output="screen", parameters=[drivers_yaml]),
        Node(package="exo4_control", executable="planner", name="planner",
             namespace=namespace, output="screen", parameters=[control_yaml]),
        Node(package="exo4_drivers", executable="trial_recorder", name="trial_recorder",
             namespace=namespace, output="screen", condition=IfCondition(
                 LaunchConfiguration("record")),
             parameters=[drivers_yaml, {"output": LaunchConfiguration("bag")}]),
    ])
