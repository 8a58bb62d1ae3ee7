# The ideal lab: motionless foundation, ideal table, surveyed lab = true lab, an IMU with
# fixed bias / scale factor / misalignment only (eq (7)/(8), no noise). The full schedule:
# six rates at 40 deg/s (10 turns = 90 s each) and six static positions (10 s each).
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
    seed: 0
lab_env_node:
  ros__parameters:
    batch_size: 400               # 1 s of sim per truth batch and /clock tick
turntable_node:
  ros__parameters:
    lab:
      latitude_deg: 48.26675      # 48 deg 16' 00.3" N (Table 1)
      gravity: 9.80745            # m/s^2 (Table 1)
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
    survey:
      latitude_deg: 48.26675
      gravity: 9.80745
