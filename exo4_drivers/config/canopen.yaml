# The CANopen backend of drive_io (`backend: canopen`): buses, node IDs, EDS files, object
# indices and unit scalings, in one file.  Loaded and checked by
# exo4_drivers.canopen.config before anything is sent on a bus.  Reference rig and wiring:
# exo4_drivers/README.md, "CANopen backend".
#
# Units: times in s (written to the devices in their own units: ms or us), scalings as
# named.  Object indices are hexadecimal; [index, subindex] for a sub-object.

schema_version: 1

master:
  node_id: 127               # the master's heartbeat COB-ID is 0x700 + node_id
  heartbeat_period: 0.05     # s, the master's heartbeat, produced from the control loop; the
                             # drives consume it (0x1016) and stop when the loop stops

# One or two buses.  1 Mbit/s with 4 drives + the analog module at 1 kHz needs two: one bus
# would carry 120.5 % worst case (README, "Bus load").  `interface` and `channel` are
# python-can's (socketcan can0 on the rig; `virtual` in the simulated rig).
buses:
  - {name: can0, interface: socketcan, channel: can0, bitrate: 1000000}
  - {name: can1, interface: socketcan, channel: can1, bitrate: 1000000}

max_bus_load: 0.75           # refuse a configuration above this worst-case load [-]

timing:
  boot_timeout: 2.0          # s, a device's boot-up frame after NMT reset communication
  sdo_timeout: 0.3           # s, one SDO answer
  device_heartbeat_period: 0.1  # s, the devices' producer heartbeat (0x1017)
  device_heartbeat_timeout: 0.25 # s, the master trips heartbeat_lost after this silence
  drive_heartbeat_timeout: 0.12  # s, the drives' consumer time for the master's heartbeat
                                 # (0x1016); > 2 master heartbeat periods.  The RPDO deadline
                                 # below is the fast host-death detection, and the one for a
                                 # hung loop thread (the backend's cycle thread still sends
                                 # SYNC and this heartbeat); this one is the second line
                                 # (docs/design/safety.md, "The loop in one thread")
  rpdo_timeout: 0.005        # s, the drives' RPDO deadline (0x1400:05 event timer), 5 periods
  tpdo_timeout: 0.5          # s, lockstep only: a cycle whose TPDOs are not all in after this
                             # wall time is closed as missing (free-running closes it at the
                             # next SYNC)

drives:
  eds: eds/exo4_cia402_drive.eds
  objects:
    controlword: 0x6040
    statusword: 0x6041
    modes_of_operation: 0x6060
    target_torque: 0x6071
    position_actual: 0x6064
    torque_sensor: [0x3160, 1]          # manufacturer-specific analog input (mV); ASSUMPTION:
                                        # check the index in the drive's firmware manual
    comm_cycle_period: 0x1006
    consumer_heartbeat: [0x1016, 1]
    producer_heartbeat: 0x1017
    abort_connection: 0x6007
    quick_stop_option: 0x605A
    disable_operation_option: 0x605C
    fault_reaction_option: 0x605E
  abort_connection_option: 2            # CiA 402 0x6007: 2 = disable voltage on a lost
                                        # heartbeat/RPDO
  fault_reaction_option: 0              # 0x605E: 0 = disable drive, motor free to rotate
  # One entry per joint, in rig.yaml joint order.
  # target_torque_per_volt: 0x6071 is in 1/1000 of the motor rated torque (0x6076).
  # ASSUMPTION: 0x6076 = k_t x 6 A (the RE40's continuous current) and the analog equivalent
  # +/-10 V = +/-15 A (rig.yaml i_s_max), so 1 V = 1.5 A = 250 per mille.
  # sensor_volts_per_count: the analog input's unit, 1 mV.
  joints:
    - {joint: q1, bus: can0, node_id: 1, target_torque_per_volt: 250.0, sensor_volts_per_count: 0.001}
    - {joint: q2, bus: can0, node_id: 2, target_torque_per_volt: 250.0, sensor_volts_per_count: 0.001}
    - {joint: q3, bus: can1, node_id: 3, target_torque_per_volt: 250.0, sensor_volts_per_count: 0.001}
    - {joint: q4, bus: can1, node_id: 4, target_torque_per_volt: 250.0, sensor_volts_per_count: 0.001}

analog_input:
  eds: eds/exo4_cia401_analog.eds
  bus: can0
  node_id: 10
  inputs: 0x6401                        # CiA 401 "read analog input 16-bit", sub 1..6 =
                                        # ua_x, ua_y, ua_z, la_x, la_y, la_z
  volts_per_count: 0.00030517578125     # +/-10 V over +/-32768 counts (10 / 32768)
