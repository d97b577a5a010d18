"""The exo4 graph on the real rig with every node its own process: `ros2 launch
exo4_drivers rig_separate.launch.py` (ROS 2 Jazzy from apt).

`exo4_description.graph.rig_layout(loop="separate")`: the same nodes, files and
arguments as rig.launch.py, but support_sensing, the planner and the current loop run
as processes of their own on topics.  For debugging a node alone; the period is not
kept this way on a 2-core PC (docs/design/chained-loop.md).
"""

from exo4_description.graph import rig_layout
from exo4_description.launch_actions import launch_description


def generate_launch_description():
    return launch_description(rig_layout(loop="separate"))
