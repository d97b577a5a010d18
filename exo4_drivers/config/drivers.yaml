# ROS parameter defaults of the exo4_drivers nodes (wildcard form: any namespace).
#
#   drive_io --ros-args -r __ns:=/exo4 --params-file $(ros2 pkg prefix exo4_drivers)/share/exo4_drivers/config/drivers.yaml
#
# Only the drivers' own settings are here.  Every number about the rig (t_s, v_c_max,
# joint ranges, dq_max, rated torques, sensor gains and offsets, force limits) defaults
# to exo4_description/config/rig.yaml, the one file with a source for each value; a
# rig-specific calibration may still override those parameters in a copy of this file
# (`drive_io --help` and `support_sensing --help` list them all).
# exo4_drivers/test/test_drivers_yaml.py keeps this file equal to the nodes' defaults.

/**/drive_io:
  ros__parameters:
    backend: topic                 # topic = the simulated rig over hw/*; daq = rig I/O (placeholder);
                                   # canopen = CiA 402 drives + CiA 401 module (README)
    canopen_config: ""             # canopen: '' = the installed config/canopen.yaml
    auto_enable: true              # the simulated rig starts enabled; false on the rig (call ~/enable)
    command_timeout: 0.5           # s wall clock a sample may wait for its command (lockstep); 0 = off
    sample_timeout: 0.0            # s without any raw sample -> sensor_stale; 0 = off (sim may pause)
    checks: [non_finite_sensor, joint_range, joint_velocity, joint_torque, sensor_out_of_range, sensor_frozen, sensor_stale, encoder_invalid]
    range_margin: 0.0              # rad beyond the Table C4 range before joint_range trips
    enable_settle_periods: 2       # samples answered with zero after ~/enable (controllers see the edge first)
    protective_hold_periods: 100   # periods a protective stop blocks ~/enable
    diagnostics_period: 0.5        # s
    controllers: []                # chained controllers in drive_io's thread (the rig: [support_sensing, planner, current_loop]); [] = separate nodes
    overrun_periods: 3             # held periods in a row (chain ticks > t_s) -> controller_overrun
    observer_every: 1              # the chained controllers publish every n-th sample (1: all, as the KUKA bags need)

/**/support_sensing:
  ros__parameters:
    filter_cutoff: 0.0             # rad/s low-pass on the published forces; 0 = off
    limit_samples: 1               # samples over the |f| limit before the protective stop (1: at once)
    checks: [sensor_out_of_range, sensor_frozen, sensor_stale]
    stale_periods: 20              # hw/support_raw this many periods behind joint_states -> sensor_stale
    tare_window: 100               # samples averaged by ~/tare_upper_arm, ~/tare_lower_arm
    trip_republish_periods: 50     # repeat the protective stop while |f| stays over the limit
    settle_speed: 0.03             # m/s: ~/enable waits while a support deflects faster (0 = off)
    settle_window: 20              # samples over which that speed is taken
    diagnostics_period: 0.5        # s
