# exo4 rig configuration: every number about the rig, in SI units.
#
# Each value names its source:
#   [paper T.A1] etc.  the paper's table (../shared/paper/exo4-paper.md)
#   [maxon RE40]       Maxon RE 40 150 W data sheet (148867 = 24 V, 148877 = 48 V)
#   [maxon GP]         Maxon GP 42 C / GP 52 C gearhead data sheets
#   [ESCON]            Maxon ESCON 50/5 servo amplifier manual
#   [ISO/TS 15066]     Annex A contact force limits
#   ASSUMPTION         not published anywhere we could find; chosen, reason given
#
# The controller reads `drives` as its *nominal* model.  The plant simulator
# reads the same file but may perturb it (exo4_sim `plant_perturbation`), so
# the compensator is always tested against a model mismatch.
#
# Angles in this file are in degrees only where the key ends in `_deg`;
# everything else is SI (m, rad, kg, N, Nm, A, V, s).

schema_version: 1

control:
  t_s: 0.001                  # s, control sampling time. ASSUMPTION (rig-data.md): not in the paper.

gravity: [0.0, 0.0, -9.81]    # m/s^2 in base (Sigma_0). ASSUMPTION: z0 up, d1 < 0 puts the
                              # shoulder below the overhead support base; worn exoskeletons
                              # tilt, so this is a run-time parameter (Section 4.2).

# Table A1, one row per homogeneous D-H transform
#   A = Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha),  theta = q[joint] (D-H angle, eq. 1)
# `parent` -> `frame`.  Interpretation (see exo4_description/README.md):
#   rows 1,2,4,5 are the joint chain Sigma_0 -> Sigma_1 -> Sigma_2 -> Sigma_3 -> Sigma_la;
#   row 3 (primed, a'_2 ...) hangs Sigma'_2 off Sigma_2 on the same link as row 4, so it
#   turns with q3; Sigma_ua = Sigma'_2 Rot_y(beta).
#   The q_0 column holds the offsets of eq. (1): q = q_m + q_0.  q'_02 = q_03 = 0.16 is the
#   same joint-3 offset written on both rows that q3 turns.
dh:
  - {frame: sigma_1, parent: base, joint: 0, a: 0.0,   d: -0.414, alpha: 1.5707963267948966}   # [paper T.A1] row 1
  - {frame: sigma_2, parent: sigma_1, joint: 1, a: 0.0,   d: 0.0,    alpha: 4.71238898038469}     # [paper T.A1] row 2, alpha_2 = 3 pi/2
  - {frame: sigma_2p, parent: sigma_2, joint: 2, a: 0.192, d: 0.049,  alpha: 0.0}                  # [paper T.A1] row 3 (a'_2, d'_2)
  - {frame: sigma_3, parent: sigma_2, joint: 2, a: 0.277, d: 0.359,  alpha: 0.0}                  # [paper T.A1] row 4
  - {frame: lower_arm_support, parent: sigma_3, joint: 3, a: 0.245, d: -0.296, alpha: 0.0}                  # [paper T.A1] row 5 (a'_3, d'_3)
beta: 0.174                   # rad, Sigma_ua = Sigma'_2 rotated about Y'_2 [paper T.A1]
q_0: [1.5707963267948966, 4.71238898038469, 0.16, 1.743]   # rad, eq. (1) offsets q_01, q_02, q_03, q'_03 [paper T.A1]

# Table A2, each link's inertia in its own frame (the frame listed), about its centre
# of gravity.  The table values are taken as the tensor entries as printed (I_xy is the
# (x, y) entry): with that sign convention all four tensors satisfy the triangle
# inequality; with the opposite one link 4 does not.  The I_origin >= m |c|^2 test
# shows they are about the CoG, not the frame origin.
links:
  - frame: sigma_1               # Link 1 in Sigma_1 [paper T.A2]
    mass: 4.161
    com: [0.0004, 0.1241, 0.2031]
    inertia: {xx: 0.1470, xy: 0.00083, xz: -0.0007, yy: 0.06973, yz: 0.05939, zz: 0.08204}
  - frame: sigma_2               # Link 2 in Sigma_2 [paper T.A2]
    mass: 3.983
    com: [-0.0013, -0.0793, 0.2299]
    inertia: {xx: 0.11879, xy: 0.00053, xz: 0.00082, yy: 0.09319, yz: -0.0426, zz: 0.02987}
  - frame: sigma_3               # Link 3 in Sigma_3 [paper T.A2]
    mass: 4.571
    com: [-0.096, -0.0149, -0.1435]
    inertia: {xx: 0.04058, xy: -0.00137, xz: -0.00913, yy: 0.08417, yz: -0.01107, zz: 0.06167}
  - frame: lower_arm_support              # Link 4 in Sigma_la [paper T.A2]
    mass: 1.715
    com: [-0.1249, -0.0346, 0.0630]
    inertia: {xx: 0.01055, xy: 0.00683, xz: 0.00793, yy: 0.02937, yz: -0.00343, zz: 0.02901}

# Table C4, one entry per joint q1..q4
joints:
  name: [q1, q2, q3, q4]
  range_deg: [[10.0, 120.0], [240.0, 350.0], [-45.0, 140.0], [10.0, 150.0]]  # D-H q [paper T.C4]
  tau_rated: [18.0, 40.0, 40.0, 18.0]        # Nm at the output shaft [paper T.C4]; peak/gear ratings (rig-data.md)
  gear_ratio: [43.0, 81.0, 81.0, 43.0]       # eta [paper T.C4]
  encoder_lines: [1024, 1600, 1600, 1024]    # lines/turn [paper T.C4]
  encoder_quadrature: 4                      # counts/line. ASSUMPTION: x4 decoding, encoder on the motor shaft
  dq_max: [2.0, 2.0, 2.0, 2.0]               # rad/s, output joint velocity limit. ASSUMPTION: safety
                                             # supervision limit, ~3x the KUKA trial's joint rates
  soft_wall_deg: 5.0                         # deg ahead of each range end where soft walls act. ASSUMPTION
  # Recovery enable (exo4_drivers.supervisor): a joint that came to rest at most this far outside
  # its range while the drives were off may be driven back in, at limited command and speed.
  recovery_margin_deg: 3.0                   # deg. ASSUMPTION: the arm sags ~0.5 deg past q2's end
                                             # in the KUKA trial (issue 16); 3 deg leaves the end stops
  recovery_fraction: 0.5                     # of v_c_max: |i_r| of a joint in recovery. ASSUMPTION: q2
                                             # holds the arm's weight at ~3.1 V of 10 V (docs/design/safety.md)
  recovery_dq: 1.0                           # rad/s, |dq| of a joint in recovery. ASSUMPTION: dq_max/2;
                                             # the wearer moves the arm at up to ~0.9 rad/s (KUKA trial)

# Drives: one motor type per joint, Tables C1 (independent), C3 (converter).
# The dependent parameters of Table C2 are computed in exo4_control.drive_model.
drive_types:
  re40_24v:                   # joints q1, q4
    r_a: 0.299                # ohm [maxon RE40 148867]
    l_a: 0.082e-3             # H [maxon RE40 148867]
    k_t: 0.0302               # Nm/A [maxon RE40 148867]
    k_s: 33.196                # rad/s/V = 317 rpm/V [maxon RE40 148867]
    j_m: 142.0e-7             # kg m^2 = 142 g cm^2 [maxon RE40 148867]
    i_0: 0.137                # A no-load current [maxon RE40 148867] (uncertain, rig-data.md)
    dq_max_motor: 793.8       # rad/s = 7580 rpm no-load speed [maxon RE40 148867]. Used as
                              # q_dot_max of Table C2 (f_m = i_0 k_t / q_dot_max): the no-load
                              # current is measured at the no-load speed. ASSUMPTION
    i_a_max_cont: 6.0         # A max. continuous current [maxon RE40 148867]
    omega_max: 1256.6         # rad/s = 12000 rpm max. speed [maxon RE40]
    j_g: 0.0031               # kg m^2 at the OUTPUT: 16.8 g cm^2 (input side) x 43^2.
                              # [maxon GP] gives it input-side; Table C2 divides by eta^2. ASSUMPTION
                              # (GP 52 C figure used for GP 42 C too, rig-data.md)
    f_g: 0.5                  # Nm s/rad gear viscous friction at the OUTPUT. ASSUMPTION: not published
    gear_efficiency: 0.72     # [maxon GP 42 C 43:1]. Plant only (the nominal model has none).
    V_dc: 24.0                # V converter supply. ASSUMPTION: motor rated voltage
    f_c: 53600.0              # Hz PWM switching frequency [ESCON]
    v_c_max: 10.0             # V max. control voltage = i_r saturation [paper Sec. 7, rig-data.md]
    i_s_max: 15.0             # A sensed current at v_c_max: +/-10 V -> +/-15 A [ESCON peak]. ASSUMPTION
    k_c: 340.7                # 1/s integral current controller gain g_c = k_c / s (form fitted to eq. C.2).
                              # ASSUMPTION: chosen so h_c k_c k_r k_a = 1/(2 tau_a) (technical optimum)
  re40_48v:                   # joints q2, q3
    r_a: 1.13                 # ohm [maxon RE40 148877]
    l_a: 0.33e-3              # H [maxon RE40 148877]
    k_t: 0.0603               # Nm/A [maxon RE40 148877]
    k_s: 16.546               # rad/s/V = 158 rpm/V [maxon RE40 148877]
    j_m: 137.0e-7             # kg m^2 [maxon RE40 148877]
    i_0: 0.0686               # A [maxon RE40 148877]
    dq_max_motor: 794.8       # rad/s = 7590 rpm no-load speed [maxon RE40 148877]; see above
    i_a_max_cont: 3.17        # A [maxon RE40 148877]
    omega_max: 1256.6         # rad/s [maxon RE40]
    j_g: 0.0110               # kg m^2 at the OUTPUT: 16.8 g cm^2 x 81^2 [maxon GP 52 C]. ASSUMPTION as above
    f_g: 0.5                  # Nm s/rad at the OUTPUT. ASSUMPTION
    gear_efficiency: 0.75     # [maxon GP 52 C 81:1]. Plant only.
    V_dc: 48.0                # V. ASSUMPTION: motor rated voltage
    f_c: 53600.0              # Hz [ESCON]
    v_c_max: 10.0             # V
    i_s_max: 15.0             # A. ASSUMPTION as above
    k_c: 604.6                # 1/s. ASSUMPTION as above
drive_of_joint: [re40_24v, re40_48v, re40_48v, re40_24v]   # [paper T.C4]: 24 V on q1, q4

# Sensors (raw signal model shared by the plant, which produces it, and exo4_drivers,
# which converts it).  ASSUMPTION: +/-10 V conditioned analog outputs.
torque_sensors:
  gain: [4.0, 8.0, 8.0, 4.0]      # Nm/V: +/-10 V spans 2.2x the rated torque. ASSUMPTION
  offset: [0.0, 0.0, 0.0, 0.0]    # V at zero torque. ASSUMPTION (the plant may perturb it)
  noise_std: [0.002, 0.002, 0.002, 0.002]  # V, plant only, seeded. ASSUMPTION

# The two mechanically decoupled 3-D compliant supports, eqs. (19)-(20)
supports:
  upper_arm:
    frame: upper_arm_support
    k_s: [1245.0, 1245.0, 1245.0]   # N/m per axis, diag K_s_ua. ASSUMPTION: the paper's
                                    # reference stiffness (Table 2) used for both supports
    travel: 0.010                   # m each way before the hard stop [paper Sec. 7]
    k_stop: 1.0e+5                  # N/m added beyond the travel. ASSUMPTION: ~100x k_s
    force_gain: [20.0, 20.0, 20.0]  # N/V per axis. ASSUMPTION: +/-10 V = +/-200 N
    force_offset: [0.0, 0.0, 0.0]   # V. ASSUMPTION
    force_limit: 150.0              # N protective stop [ISO/TS 15066 quasi-static, upper arm]
    noise_std: [0.005, 0.005, 0.005]  # V, plant only. ASSUMPTION
  lower_arm:
    frame: lower_arm_support
    k_s: [1245.0, 1245.0, 1245.0]   # N/m, diag K_s_la; the paper's reference [paper Table 2]
    travel: 0.010                   # m [paper Sec. 7]
    k_stop: 1.0e+5                  # N/m. ASSUMPTION
    force_gain: [20.0, 20.0, 20.0]  # N/V. ASSUMPTION
    force_offset: [0.0, 0.0, 0.0]   # V. ASSUMPTION
    force_limit: 160.0              # N protective stop [ISO/TS 15066 quasi-static, lower arm]
    noise_std: [0.005, 0.005, 0.005]  # V, plant only. ASSUMPTION

# Controller defaults (exo4_control).  Run-time ROS parameters start from these.
planner:
  m_vd: [0.5, 0.5, 0.5]        # kg desired mass M_vd [paper Fig. 16a, m_vd = 0.5]
  b_vd_per_m_vd: 40.0          # 1/s, b_vd = 40 m_vd [paper Sec. 5]
  k_vd: [0.0, 0.0, 0.0]        # N/m desired stiffness K_vd. ASSUMPTION: the paper gives none;
                               # 0 keeps (4) overdamped with b = 40 m and makes the support transparent
  k_hat_s_la: [1245.0, 1245.0, 1245.0]  # N/m stiffness estimate of eq. (22). ASSUMPTION: = K_s_la
  k_f: [1.0, 1.0, 1.0]         # (N/N) force controller K_f of eq. (6). ASSUMPTION
  f_hd_ua: [0.0, 0.0, 0.0]     # N desired upper-arm force, zero = transparent [paper Sec. 4.1]
  m_xi: [0.1, 0.1, 0.1, 0.1]   # kg m^2 null-space mass M_xi of eq. (8). ASSUMPTION
  b_xi: [4.0, 4.0, 4.0, 4.0]   # Nm s/rad null-space damping B_xi of eq. (8). ASSUMPTION: 40 M_xi
  human_acc_cutoff: 62.8       # rad/s (10 Hz) cut-off of the x_hat_h_la acceleration filter.
                               # ASSUMPTION: 2x the 5 Hz human band [paper Sec. 5]
  jacobian_damping: 0.01       # m, damped least squares lambda for J_v_la^+. ASSUMPTION
  restart_time: 0.05           # s: after a (re)start ddq_r fades in with this time constant, so
                               # that an arm still moving when the drives take it again is not
                               # braked at once by the impedance's damping (exo4_control.Planner).
                               # ASSUMPTION, MEASURED (test/test_faults_cores.py)
  # Soft start after a stop (every reset of the planner and current_loop nodes after their
  # first, i.e. a re-enable): the planner's desired mass starts at soft_start_mass and blends
  # linearly to m_vd over soft_start_time, and current_loop fades c(s) in (and tau_hold out) with
  # that time constant instead of mode_transfer_time.  After a long stop the lower-arm support
  # may rest in its hard stop (k_stop = 1e5 N/m) while the wearer drags the arm: at m_vd = 0.5 kg
  # that admittance is unstable (sqrt(k_stop/m_vd) = 450 rad/s, far above c(s)'s 130 rad/s), at
  # 50 kg it is not, and a c(s) back within 50 ms fights the wearer up to the torque limits.
  soft_start_mass: 50.0        # kg. ASSUMPTION, MEASURED in the KUKA trial (docs/design/safety.md "Soft start")
  soft_start_time: 1.0         # s. ASSUMPTION, MEASURED in the KUKA trial (docs/design/safety.md "Soft start")
current_loop:
  mode: dob_dltc               # dob_dltc | sltc | none [paper Sec. 5, Fig. 11]
  # The default design is for the arm (c(s) for drive + link), not the paper's, which is
  # unstable on this rig model at t_s = 1 ms: docs/design/current-loop.md.
  omega_c: 30.0                # rad/s DLTC cut-off, eq. (13): gravity and the slow load only,
                               # its lag kept out of c(s)'s crossover. ASSUMPTION, MEASURED (doc)
  omega_oc_per_omega_n: 0.2    # omega_oc = 0.2 omega_n [paper Sec. 4.3.1]
  position_bandwidth: 130.0    # rad/s crossover of c(s), eq. (18): above what the impedance law
                               # needs (exo4_control.min_joint_bandwidth). MEASURED (doc)
  position_phase_margin_deg: 60.0   # deg phase margin of c(s). ASSUMPTION
  position_load_inertia: [1.38, 1.09, 0.52, 0.056]   # kg m^2 at the output, the largest diagonal
                               # of M(q) over Table C4's ranges (test_ctl_position_control). ASSUMPTION
  position_rolloff: 1000.0     # rad/s roll-off pole of c(s) against encoder quantisation
                               # (0 = none, eq. 18 as printed). ASSUMPTION, MEASURED (doc)
  mode_transfer_time: 0.05     # s: a mode or design change's step in i_r is faded out over this
                               # time constant (bumpless transfer). ASSUMPTION
  # In drive_io's thread (controller: current_loop): more than reference_stale_ticks ticks in a
  # row on a planner reference more than reference_max_age periods old trip reference_stale.
  reference_max_age: 3         # control periods (stamps): 3 tolerated, 5-6 unstable in the KUKA
                               # trial. MEASURED (docs/design/safety.md, test_joint_loop_rate)
  reference_stale_ticks: 50    # ticks: a planner hiccup of < 50 ms rides through. ASSUMPTION
  # The paper's design (overrides of the keys above): c(s) on the drive alone, for
  # comparison (`--design paper`); NOT verified by the fault-injection suite: not for the rig.
  paper_design:
    omega_c: 314.16            # rad/s (50 Hz). ASSUMPTION: a decade under the 500 Hz Nyquist rate
    position_bandwidth: 62.8   # rad/s (10 Hz). ASSUMPTION
    position_load_inertia: [0.0, 0.0, 0.0, 0.0]   # none, as in Sec. 4.3.2
    position_rolloff: 0.0      # none, as in eq. (18)

# Driver defaults (exo4_drivers drive_io / support_sensing; the in-process runner's
# DriverSettings).  Run-time ROS parameters start from these.
drivers:
  velocity_cutoff: 314.16      # rad/s (50 Hz) first-order low-pass on the encoders' dq
                               # difference estimate. ASSUMPTION: a decade above the human band
  watchdog_periods: 5          # control periods without a fresh command before the drives stop.
                               # ASSUMPTION: 5 ms at t_s = 1 ms, beyond DDS jitter, far below
                               # the arm's mechanical time constants
  frozen_samples: 20           # samples a sensor channel may stay bit-identical while another
                               # changes before sensor_frozen trips. ASSUMPTION
  analog_range: 10.0           # V, sensor volts at/beyond +/- this trip sensor_out_of_range:
                               # the conditioned +/-10 V inputs (torque_sensors). ASSUMPTION
  settle_speed: 0.03           # m/s: support_sensing holds ~/enable back while a support deflects
                               # faster than this (the arm still swings against the wearer, e.g.
                               # bouncing in the hard stop). ASSUMPTION, MEASURED in the KUKA trial
                               # (docs/design/safety.md "Soft start")
  settle_window: 20            # samples over which that speed is taken. ASSUMPTION: the plant's
                               # sensor noise (0.1 N: 80 um in the travel) gives 5.7 mm/s rms over
                               # 20 ms, 1/5 of settle_speed (over 10 ms it held the enable back)

# The joint-level loop (plant sampling, drivers, current loop) at a real-time target's rate,
# the planner staying at control.t_s: a study option of the in-process runner (--joint-loop);
# the ROS graph runs everything at control.t_s.  Why, and what it showed:
# docs/design/current-loop.md.
joint_loop:
  t_s: 1.0e-4                  # s (10 kHz). ASSUMPTION, see above; divides control.t_s
  omega_c: 1.0e+4              # rad/s DLTC cut-off at joint_loop.t_s: 0.32 of its Nyquist
                               # rate, as 1000 rad/s is at 1 ms. ASSUMPTION

# Plant profiles of the in-process experiment runner (exo4_sim.profiles, exo4-experiment
# --profile).  `rig` is the plant above as it is (Section 7's rig; the ROS graph always
# runs it).  `paper` makes the assumptions of the paper's Section 5 Simulink study,
# which differ from the rig's: changing these keys changes what "paper" means.
sim_profiles:
  paper:
    support_stops: false       # "compliant arm-supports ... modelled as pure stiffness matrices
                               # K_s using (19)" [paper Sec. 5]: no 10 mm travel, no hard stop
    gear_loss: false           # "CCDC-drives ... modelled using Eqs. (10) and (11)" [paper Sec. 5]:
                               # viscous friction f_g only, no torque-proportional gear loss
    perturbation: nominal      # the Simulink plant is the nominal model [paper Sec. 5]
    rated_torque_at_v_c_max: true   # drive scaling: i_s_max = tau_rated / (eta k_t), so |i_r| =
                               # 10 V asks for Table C4's rated output torque (q1, q4: 13.9 A;
                               # q2, q3: 8.19 A, inside the ESCON's 15 A peak), and k_c scales
                               # with 1/h_c to keep the current loop's technical optimum.
                               # ASSUMPTION: the paper says only that 10 V saturates [paper Sec. 7]
    reference_same_tick: true  # the current loop uses the planner's q_r of the same tick (one
                               # Simulink model, no transport delay), not the one before. ASSUMPTION
    linear_drives: true        # "CCDC-drives ... modelled using Eqs. (10) and (11)" [paper Sec. 5]:
                               # linear transfer functions, no 10 V or current limit (the 10 V
                               # saturation appears in Sec. 7 only); profile `paper_rated` keeps it

# Imperfections of a real rig the plant can add, each switched on by name (exo4_sim.
# imperfections, exo4-experiment --imperfections NAME ...).  Off unless asked for: the ROS
# graph and the figures run without them.  Each value is physics or a stated assumption,
# never fitted to a result (docs/design/section5.md, "A rig that lags").
imperfections:
  gear_coulomb: [0.41, 0.80, 0.80, 0.41]   # Nm at the output, load-independent gearhead drag:
                               # ASSUMPTION 2 % of the rated input torque of a GP 42 C / GP 52 C
                               # (15 / 30 Nm continuous output at 72 / 75 %: 0.48 / 0.49 Nm in)
  backlash_deg: [1.0, 1.0, 1.0, 1.0]   # deg at the output, full play.  ASSUMPTION: ~1 deg average
                               # no-load backlash of standard maxon planetary heads (their
                               # low-backlash GP 32 BZ is sold as 0.15-0.5 deg); not checked
                               # against the GP 42 C / 52 C sheets
  drift_tc: 5.0e-4             # 1/K, zero drift of the strain-gauge conditioners, 0.05 %FS/K.
                               # ASSUMPTION: a usual data-sheet figure for such amplifiers
  drift_full_scale: 10.0       # V, the conditioners' full scale (rig.yaml sensors: +/-10 V)
  drift_temperature_rate: 1.7e-3   # K/s (1 K per 10 min) while the electronics warm up. ASSUMPTION
  mount_stiffness: 2.8e+4      # N/m, base mount in series with each support.  ASSUMPTION: a 1 m
                               # cantilever of 45 x 45 mm aluminium profile, 3 E I / L^3 with
                               # E = 70 GPa, I = 13.3 cm^4
  fine_encoder_factor: 1024    # lines multiplier of the `no_quantization` switch (an encoder so
                               # fine its counts no longer matter). ASSUMPTION
