"""The simulated exo4 graph via `ros2 launch exo4_sim sim.launch.py` (ROS 2 Jazzy from apt).

The `separate` loop layout: every node its own process (sim_chained.launch.py: the rig's
`chained` one).

The nodes of `exo4_description.graph.sim_layout()`, the graph `exo4-bringup run` starts
too (which is what this repository runs, because `launch` / `launch_ros` are not in its
PyPI wheels): the virtual rig `plant`, the drivers `drive_io` and `support_sensing`, the
controllers `planner` and `current_loop`, and optionally `trial_recorder`, in the
robot's namespace, each with its package's YAML defaults and the arguments below.  In
lockstep every node runs on the plant's /clock (use_sim_time); the plant starts by itself
once the graph is connected (sim.yaml autostart).

    ros2 launch exo4_sim sim.launch.py k_s_la:=312.0 record:=true bag:=/tmp/kuka_312

Arguments: namespace, mode (lockstep | free_running), trial, duration, kuka_turns,
k_s_la (N/m, every axis; also the planner's estimate k_hat_s_la), compensator, seed,
noise, record, bag.  test/test_install_layout.py runs this file against stand-ins of
launch / launch_ros and checks that it starts the layout's nodes with real parameters.
"""

from exo4_description.graph import sim_layout
from exo4_description.launch_actions import launch_description


def generate_launch_description():
    return launch_description(sim_layout())
