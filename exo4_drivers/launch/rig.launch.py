"""The exo4 graph on the real rig: `ros2 launch exo4_drivers rig.launch.py` (ROS 2 Jazzy).

The nodes of `exo4_description.graph.rig_layout()`: drive_io with the hardware backend
(`backend:=...`, see exo4_drivers/README.md; `daq` is a PLACEHOLDER that refuses to
start), the drives disabled at start (call `ros2 service call /exo4/drive_io/enable
std_srvs/srv/Trigger` once the operator is ready), a 10 ms stale-sample trip, hosting
the chain support_sensing -> planner -> current_loop in its own thread (`controllers`,
docs/design/chained-loop.md; rig_separate.launch.py runs them as processes); and
trial_recorder when record:=true.
Free-running on the wall clock (no /clock on the rig).  `launch` and `launch_ros` are not
in this repository's PyPI wheels; exo4_drivers/test/test_rig_launch.py runs this file
against stand-ins and checks the nodes and parameters it starts.

    ros2 launch exo4_drivers rig.launch.py namespace:=/exo4 record:=true bag:=/data/run1
"""

from exo4_description.graph import rig_layout
from exo4_description.launch_actions import launch_description


def generate_launch_description():
    return launch_description(rig_layout())
