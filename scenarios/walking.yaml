# The ideal lab on the floating foundation of Table 1 with a person (800 N, 2.2 steps/s,
# Bachmann & Ammann's load factors) walking to and fro along the block's long edge all through
# the calibration (paper section 3, Figure 6). No ground waves.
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
        walking:
          enabled: true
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
