# tiny.yaml with a tactical-grade IMU (seeded noise, turn-on bias): Monte Carlo tests.
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
lab_env_node:
  ros__parameters:
    batch_size: 40
imu_node:
  ros__parameters:
    grade: tactical
calibration_node:
  ros__parameters:
    rate_deg_s: 360.0
    rate_turns: 1
    static_window_s: 0.25
    settle_hold_s: 0.1
    credit_window_s: 0.25
