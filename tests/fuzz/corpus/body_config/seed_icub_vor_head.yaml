# Body config of the rotatory VOR experiment (docs/model.md §7.5, 7.6). Read by body_server/body_config.cpp.
urdf: icub_vor_head.urdf            # relative to this file

physics:
  step_us: 1000                     # physics and servo step (docs/model.md §7.6: Gazebo/ODE 1 ms)
  window_steps: 10                  # 10 physics steps per 10 ms co-simulation window
  # semi_implicit_euler: the docs/model.md §7.6 reference (Simbody forward dynamics every 1 ms step).
  # semi_implicit_euler_window: the same scheme with M(q) and the bias forces evaluated once per
  #   window; exact for this model (parallel yaw axes: M constant, no bias), measured equal to the
  #   reference within 4e-15 over 6 s (tests/body/test_reference.cpp), and ~10x faster.
  # rk_merson: Simbody's error-controlled RK-Merson between the 1 ms servo updates (slow).
  integrator: semi_implicit_euler_window
  rk_accuracy: 1.0e-6
  gravity_m_s2: [0, 0, -9.8]

sensors:
  joint_state_lag_steps: 1          # docs/model.md §7.5: state after 9 of 10 steps (T_n + 9 ms); 0 = T_n + 10 ms
  gyro_link: head                   # vestibular option: head angular velocity in the head frame

# docs/model.md §7.6 / Q12: neck pitch/roll and eye tilt locked at 0 (welded; still reported, at 0).
locked_joints: [neck_pitch, neck_roll, eye_tilt]

# docs/model.md §7.4 / Q13: virtual joints eye_version (mean) and eye_vergence (difference) of the pans.
eye_version:
  left: left_eye_pan
  right: right_eye_pan
  split: both_equal                 # or preserve_vergence (the exact variant of docs/model.md §7.4)

# docs/model.md §7.5: per-joint PID (gains of the robot initialisation plugin), integral clamp, torque clip.
servos:
  neck_yaw:
    position: {kp: 50, ki: 7, kd: 0.1}
    velocity: {kp: 12, ki: 10, kd: 0.0001}
    i_min_N_m: -10
    i_max_N_m: 10
    torque_limit_N_m: 1000
  left_eye_pan:
    position: {kp: 50, ki: 7, kd: 0.1}
    velocity: {kp: 2, ki: 0.1, kd: 0.003}
    i_min_N_m: -10
    i_max_N_m: 10
    torque_limit_N_m: 1000
  right_eye_pan:
    position: {kp: 50, ki: 7, kd: 0.1}
    velocity: {kp: 2, ki: 0.1, kd: 0.003}
    i_min_N_m: -10
    i_max_N_m: 10
    torque_limit_N_m: 1000
