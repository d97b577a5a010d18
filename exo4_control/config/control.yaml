# ROS parameter defaults of the exo4_control nodes (wildcard form: any namespace).
#
#   planner --ros-args -r __ns:=/exo4 --params-file $(ros2 pkg prefix exo4_control)/share/exo4_control/config/control.yaml
#
# Only ROS-side settings live here.  Every gain, impedance, stiffness estimate and filter
# cut-off defaults to exo4_description/config/rig.yaml (`planner`, `current_loop`), the one
# file that gives a source for each number; `planner --help` and `current_loop --help`
# list them.  A value mirrored from rig.yaml (`mode`) is checked to agree with it by
# exo4_control/test/test_planner_node.py, which also checks that every key here is a
# parameter the node declares.

/**/planner:
  ros__parameters:
    sync: auto                 # lockstep when use_sim_time (the lockstep plant's /clock), else free_running
    blend_time: 0.5            # s, a gain change at run time is blended in over this time
    diagnostics_period: 0.5    # s

/**/current_loop:
  ros__parameters:
    sync: auto                 # lockstep: use the planner's reference of the previous tick
    mode: dob_dltc             # mirrors rig.yaml current_loop.mode
    diagnostics_period: 0.5    # s
