# Issue 17, the acentric UUT's mechanism a alone: the 1 kg UUT 0.1 m along x_t1 of
# uut_offset.yaml loads each gimbal's servo with its gravity, centrifugal and Euler torque
# T_k = e_k . (r x F); the servo yields T / K_servo (K_servo = J (2 pi f_bw)^2, ASSUMED
# J = 8, 3, 0.8 kg m^2 and f_bw = 10, 15, 20 Hz: 31.6e3, 26.6e3, 12.6e3 N m/rad), which the
# resolver sees (so does the calibration's reference motion), and the structure between
# resolver and payload twists T / K_struct more (first torsional mode ASSUMED 60, 80, 100
# Hz: 1.14e6, 0.76e6, 0.32e6 N m/rad), which it does not see. No bearing tilt, no foundation
# rocking (environment off). Settle tolerances as uut_offset.yaml (the servo error is up to
# 16" on the inner axis). Same IMU and schedule as ideal.yaml.
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
    seed: 0
lab_env_node:
  ros__parameters:
    batch_size: 100
turntable_node:
  ros__parameters:
    lab:
      latitude_deg: 48.26675      # 48 deg 16' 00.3" N (Table 1)
      gravity: 9.80745            # m/s^2 (Table 1)
    uut:
      mass_kg: 1.0
      lever_arm_m: [0.1, 0.0, 0.0]   # r_t1(G_UUT), m
    acentric:
      enabled: true
      bearing: false                 # mechanism a only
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
