# Paper section 7, test case 'UUT positioning': a 1 kg UUT placed 0.1 m along x_t1 from the
# rotation axis (the true lever arm r_t1); the calibration assumes it centred
# (calibration_node.uut.lever_arm_m stays [0, 0, 0]). The off-axis mass is also an unbalance:
# its centrifugal force rocks the floating foundation (lab_env_node, ground waves off), the
# mechanism through which the paper's 'UUT positioning' case reaches the gyro calibration.
# Its load on the table (issue 17, turntable_node acentric.*, ASSUMED AC3350-class values:
# turntable_node.schema): the gravity, centrifugal and Euler torques on each gimbal's servo
# (angle error T / K_servo, K_servo = J (2 pi f_bw)^2, seen by the resolver, plus the twist
# T / K_struct beyond it, unseen) and the bearings' elastic tilt under the moment (unseen).
# uut_offset_servo.yaml and uut_offset_bearing.yaml hold each mechanism alone.
# The servo error (up to 16" on the inner axis, 7.6" on the middle, varying at the spin
# rate in rate poses) is in the joint states: the settle tolerances are widened to 36" and
# 1e-2 deg/s so that every pose settles.
# Same IMU (bias / scale factor / misalignment, eq (7)/(8), no noise) and schedule as
# ideal.yaml; the surveyed lab equals the true lab unless stated.
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
    seed: 0
lab_env_node:
  ros__parameters:
    batch_size: 100
    environment:
      enabled: true
      ground:
        road:
          enabled: false
        subway:
          enabled: false
      loads:
        unbalance:
          enabled: true
          mass: 1.0
          offset: [0.1, 0.0, 0.0]   # = turntable_node uut.lever_arm_m
turntable_node:
  ros__parameters:
    lab:
      latitude_deg: 48.26675      # 48 deg 16' 00.3" N (Table 1)
      gravity: 9.80745            # m/s^2 (Table 1)
    uut:
      mass_kg: 1.0
      lever_arm_m: [0.1, 0.0, 0.0]   # r_t1(G_UUT), m
    acentric:
      enabled: true                  # servos and bearings under the unbalance (defaults)
imu_node:
  ros__parameters:
    frame_id: uut
    gyro:
      bias: [1.0e-5, -2.0e-5, 3.0e-5]                  # rad/s (~2, 4, 6 deg/h)
      scale_factor: [1.0e-4, -2.0e-4, 3.0e-4]
      misalignment: [0.0, 1.0e-4, -2.0e-4, 3.0e-4, 0.0, -1.0e-4, 2.0e-4, -3.0e-4, 0.0]
    accel:
      bias: [1.0e-3, -2.0e-3, 3.0e-3]                  # m/s^2 (~0.1, 0.2, 0.3 mg)
      scale_factor: [2.0e-4, -1.0e-4, 5.0e-5]
      misalignment: [0.0, -1.0e-4, 2.0e-4, 1.0e-4, 0.0, -3.0e-4, -2.0e-4, 3.0e-4, 0.0]
calibration_node:
  ros__parameters:
    schedule: six_rate_six_position
    rate_deg_s: 40.0
    rate_turns: 10
    static_window_s: 10.0
    settle_position_tol_deg: 0.01    # 36": above the servo's 16" under the gravity torque
    settle_rate_tol_deg_s: 0.01      # above its rate in rate poses (16" x 40 deg/s = 3e-3 deg/s)
    survey:
      latitude_deg: 48.26675
      gravity: 9.80745
