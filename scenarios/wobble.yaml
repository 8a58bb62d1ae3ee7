# Paper section 7, test case 'Wobble': 0.27" average axis tilt (Figure 9b).
# The paper's wobble model comes from measurements that are not published; here each axis
# tilts on a circular cone (order 1) of 0.27" (Wobble.mean_tilt = 0.27"), phases ASSUMED.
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
turntable_node:
  ros__parameters:
    lab:
      latitude_deg: 48.26675      # 48 deg 16' 00.3" N (Table 1)
      gravity: 9.80745            # m/s^2 (Table 1)
    gimbals:
      outer:
        wobble:                       # circular cone, 0.27" tilt: tau = 0.27" [cos, sin](theta + p)
          orders: [1]
          amplitude_arcsec: [0.27, 0.27]
          phase_deg: [0.0, -90.0]
      middle:
        wobble:                       # circular cone, 0.27" tilt: tau = 0.27" [cos, sin](theta + p)
          orders: [1]
          amplitude_arcsec: [0.27, 0.27]
          phase_deg: [120.0, 30.0]
      inner:
        wobble:                       # circular cone, 0.27" tilt: tau = 0.27" [cos, sin](theta + p)
          orders: [1]
          amplitude_arcsec: [0.27, 0.27]
          phase_deg: [240.0, 150.0]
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
