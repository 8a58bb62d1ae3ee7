# tiny.yaml on the moving lab: trucks on the road, a walking person and a 16 kg unbalance at
# 0.2 m (spun at the schedule's 360 deg/s), all through the floating foundation.
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
lab_env_node:
  ros__parameters:
    batch_size: 40
    environment:
      enabled: true
      ground:
        road:
          repeat_period: 5.0
          t_closest: 2.0
        subway:
          enabled: false
      loads:
        walking:
          enabled: true
        unbalance:
          enabled: true
turntable_node:
  ros__parameters:
    uut:
      mass_kg: 16.0
imu_node:
  ros__parameters:
    gyro:
      bias: [1.0e-5, -2.0e-5, 3.0e-5]
      scale_factor: [1.0e-4, -2.0e-4, 3.0e-4]
      misalignment: [0.0, 1.0e-4, -2.0e-4, 3.0e-4, 0.0, -1.0e-4, 2.0e-4, -3.0e-4, 0.0]
    accel:
      bias: [1.0e-3, -2.0e-3, 3.0e-3]
      scale_factor: [2.0e-4, -1.0e-4, 5.0e-5]
      misalignment: [0.0, -1.0e-4, 2.0e-4, 1.0e-4, 0.0, -3.0e-4, -2.0e-4, 3.0e-4, 0.0]
calibration_node:
  ros__parameters:
    rate_deg_s: 360.0
    rate_turns: 1
    static_window_s: 0.25
    settle_hold_s: 0.1
    credit_window_s: 0.25
