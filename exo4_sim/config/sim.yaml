# ROS parameter defaults of the virtual rig (exo4_sim `plant`), wildcard form.
#
#   plant --ros-args -r __ns:=/exo4 --params-file $(ros2 pkg prefix exo4_sim)/share/exo4_sim/config/sim.yaml
#
# ROS-side settings only: how the plant is clocked and what it plays.  The rig's numbers
# (t_s, support stiffness, sensor gains and noise, drive parameters) come from
# exo4_description/config/rig.yaml; `plant --help` lists every parameter.
# exo4_sim/test/test_plant_node.py checks that each key here is a declared parameter and
# that these values equal the node's defaults.

/**/plant:
  ros__parameters:
    mode: lockstep                                   # lockstep | free_running
    trial: kuka                                      # kuka | step_q1..step_q4 | step_all | none
    duration: 0.0                                    # s, 0 = the trial's own length
    kuka_turns: 2.0                                  # revolutions after the 1 s ramp
    barrier_topics: [hw/drive_command, joint_reference, current_command]   # lockstep: answers awaited per sample
    lockstep_timeout: 2.0                            # s wall, then advance with zero i_r (warned)
    stiffness_blend_time: 0.5                        # s, run-time k_s changes are blended in
    perturbation: default                            # default (modest mismatch) | nominal
    seed: 0                                          # sensor noise seed
    noise: true                                      # rig.yaml sensor noise on
    substeps: 4                                      # integration sub-steps per t_s
    hold_at_start: false                             # true: drives already holding the arm at t = 0
    autostart: true                                  # start by itself once connected; bringup sets false and calls ~/start
    start_delay: 1.0                                 # s wall after the graph looks connected
    clock_every: 10                                  # /clock every 10th sample (100 Hz plant time): ~20 % faster lockstep
    on_end: hold                                     # hold | exit
    diagnostics_period: 0.5                          # s
