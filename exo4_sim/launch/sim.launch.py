"""The simulated exo4 graph via `ros2 launch exo4_sim sim.launch.py` (ROS 2 Jazzy from apt).

The same nodes as `exo4-bringup run` (which is what this repository runs, because
`launch` / `launch_ros` are not in its PyPI wheels): the virtual rig `plant`, the drivers
`drive_io` and `support_sensing`, the controllers `planner` and `current_loop`, and
optionally `trial_recorder`, all in the robot's namespace, each with its package's YAML
defaults and the arguments below.  In lockstep every node runs on the plant's /clock
(use_sim_time), which also makes the planner and the current loop synchronise by stamp;
the plant starts by itself once the graph is connected (sim.yaml autostart).

    ros2 launch exo4_sim sim.launch.py k_s_la:=312.0 record:=true bag:=/tmp/kuka_312

Arguments: namespace, mode (lockstep | free_running), trial, duration, kuka_turns,
k_s_la (N/m, every axis; also the planner's estimate k_hat_s_la), compensator, seed,
noise, record, bag.  exo4_sim/test: test/test_install_layout.py checks that the
packages, executables and parameter names here are the real ones.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from exo4_description.config import load_rig


def generate_launch_description() -> LaunchDescription:
    rig = load_rig()
    namespace = LaunchConfiguration("namespace")
    lockstep = PythonExpression(["'", LaunchConfiguration("mode"), "' == 'lockstep'"])
    k = LaunchConfiguration("k_s_la")
    k3 = ParameterValue(["[", k, ", ", k, ", ", k, "]"], value_type=list[float])
    clock = {"use_sim_time": ParameterValue(lockstep, value_type=bool)}
    sim_yaml = PathJoinSubstitution([FindPackageShare("exo4_sim"), "config", "sim.yaml"])
    control_yaml = PathJoinSubstitution([FindPackageShare("exo4_control"), "config",
                                         "control.yaml"])
    drivers_yaml = PathJoinSubstitution([FindPackageShare("exo4_drivers"), "config",
                                         "drivers.yaml"])
    args = [
        DeclareLaunchArgument("namespace", default_value="/exo4", description="robot namespace"),
        DeclareLaunchArgument("mode", default_value="lockstep",
                              description="lockstep | free_running"),
        DeclareLaunchArgument("trial", default_value="kuka",
                              description="kuka | step_q1..step_q4 | step_all | none"),
        DeclareLaunchArgument("duration", default_value="0.0",
                              description="s of plant time, 0 = the trial's own length"),
        DeclareLaunchArgument("kuka_turns", default_value="2.0",
                              description="revolutions of the KUKA circle"),
        DeclareLaunchArgument("k_s_la", default_value=repr(float(rig.lower_arm.k_s[0])),
                              description="N/m lower-arm support stiffness and its estimate"),
        DeclareLaunchArgument("compensator", default_value=rig.current_loop.mode,
                              description="dob_dltc | sltc | none"),
        DeclareLaunchArgument("seed", default_value="0", description="sensor-noise seed"),
        DeclareLaunchArgument("noise", default_value="true", description="sensor noise"),
        DeclareLaunchArgument("record", default_value="false",
                              description="start trial_recorder"),
        DeclareLaunchArgument("bag", default_value="", description="bag directory to create"),
    ]
    nodes = [
        Node(package="exo4_sim", executable="plant", name="plant", namespace=namespace,
             output="screen",
             parameters=[sim_yaml, {
                 "mode": LaunchConfiguration("mode"),
                 "trial": LaunchConfiguration("trial"),
                 "duration": ParameterValue(LaunchConfiguration("duration"), value_type=float),
                 "kuka_turns": ParameterValue(LaunchConfiguration("kuka_turns"),
                                              value_type=float),
                 "k_s_la": k3,
                 "seed": ParameterValue(LaunchConfiguration("seed"), value_type=int),
                 "noise": ParameterValue(LaunchConfiguration("noise"), value_type=bool)}]),
        Node(package="exo4_drivers", executable="drive_io", name="drive_io",
             namespace=namespace, output="screen", parameters=[drivers_yaml, clock]),
        Node(package="exo4_drivers", executable="support_sensing", name="support_sensing",
             namespace=namespace, output="screen", parameters=[drivers_yaml, clock]),
        Node(package="exo4_control", executable="planner", name="planner",
             namespace=namespace, output="screen",
             parameters=[control_yaml, clock, {"k_hat_s_la": k3}]),
        Node(package="exo4_control", executable="current_loop", name="current_loop",
             namespace=namespace, output="screen",
             parameters=[control_yaml, clock, {"mode": LaunchConfiguration("compensator")}]),
        Node(package="exo4_drivers", executable="trial_recorder", name="trial_recorder",
             namespace=namespace, output="screen", condition=IfCondition(
                 LaunchConfiguration("record")),
             parameters=[clock, {"output": LaunchConfiguration("bag"),
                                 "stiffness": ParameterValue(k, value_type=float),
                                 "compensator": LaunchConfiguration("compensator"),
                                 "trial_type": LaunchConfiguration("trial"),
                                 "seed": ParameterValue(LaunchConfiguration("seed"),
                                                        value_type=int)}]),
    ]
    return LaunchDescription(args + nodes)
