"""The simulated exo4 graph in the rig's loop layout: `ros2 launch exo4_sim
sim_chained.launch.py` (ROS 2 Jazzy from apt).

As sim.launch.py, with support_sensing, the planner and the current loop hosted in
drive_io's thread (`exo4_description.graph.sim_layout(loop="chained")`, the layout of
rig.launch.py); the arguments are the same.

    ros2 launch exo4_sim sim_chained.launch.py record:=true bag:=/tmp/kuka_chained
"""

from exo4_description.graph import sim_layout
from exo4_description.launch_actions import launch_description


def generate_launch_description():
    return launch_description(sim_layout(loop="chained"))
