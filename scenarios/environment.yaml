# Every source of the lab environment together (paper sections 2 and 3): trucks on the road
# (one per 60 s, ASSUMED), the subway, the wind tunnel and machinery (ASSUMED values, see
# lab_env_node/environment.py), a walking person, the 16 kg / 0.2 m unbalance at 400 deg/s
# and the reaction moments of the table's drives.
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
          enabled: true
          repeat_period: 60.0
        subway:
          enabled: true
        wind_tunnel:
          enabled: true
        machinery:
          enabled: true
      loads:
        walking:
          enabled: true
        unbalance:
          enabled: true
          mass: 16.0
          offset: [0.2, 0.0, 0.0]
        reaction:
          enabled: true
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
