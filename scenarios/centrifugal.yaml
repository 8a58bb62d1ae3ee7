# The paper's worst case of section 3, Figure 7: a 16 kg payload with its centre of gravity
# 0.2 m off the inner axis, spun at 400 deg/s; its centrifugal force m r w^2 = 156 N rotates with
# the gimbal and rocks the foundation. The IMU itself sits on the axis (lever arm 0). The gyro
# poses run at 400 deg/s (40 turns = 36 s each). No ground waves.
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
          mass: 16.0
          offset: [0.2, 0.0, 0.0]
turntable_node:
  ros__parameters:
    uut:
      mass_kg: 16.0               # payload + adapter: the AC3350's limit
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
    rate_deg_s: 400.0
    rate_turns: 40
    static_window_s: 10.0
    survey:
      latitude_deg: 48.26675
      gravity: 9.80745
