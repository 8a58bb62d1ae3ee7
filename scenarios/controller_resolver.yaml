# Paper section 7, test case 'Controller/resolver': position and rate inaccuracy of the
# table (section 5). Per axis: resolver error 1" (1st) + 0.5" (2nd harmonic) + 0.2" white
# noise, controller tracking error 0.3" RMS up to 2 Hz, rate ripple 8/5/50 ppm at orders
# 1/2/16 of the angle (angle errors 1.6", 0.5", 0.6") and a 0.5 ppm mean rate error: positioning
# error < 5", turn-average rate error < 2 ppm (ASSUMED values within the paper's figures).
# The calibration node sees the resolver's joint states: its settle tolerances (defaults
# 3.6" and 1e-3 deg/s) are widened to 18" and 1e-2 deg/s so that every pose settles.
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
    imperfections:
      outer:
        resolver:
          orders: [1, 2]
          amplitude_arcsec: [1.0, 0.5]
          phase_deg: [0.0, 60.0]
          noise_arcsec: 0.2
        tracking:
          rms_arcsec: 0.3
          bandwidth_hz: 2.0
        rate:
          orders: [1, 2, 16]
          ripple_ppm: [8.0, 5.0, 50.0]
          phase_deg: [0.0, 30.0, 60.0]
          mean_error_ppm: 0.5
      middle:
        resolver:
          orders: [1, 2]
          amplitude_arcsec: [1.0, 0.5]
          phase_deg: [20.0, 60.0]
          noise_arcsec: 0.2
        tracking:
          rms_arcsec: 0.3
          bandwidth_hz: 2.0
        rate:
          orders: [1, 2, 16]
          ripple_ppm: [8.0, 5.0, 50.0]
          phase_deg: [0.0, 30.0, 120.0]
          mean_error_ppm: 0.5
      inner:
        resolver:
          orders: [1, 2]
          amplitude_arcsec: [1.0, 0.5]
          phase_deg: [40.0, 60.0]
          noise_arcsec: 0.2
        tracking:
          rms_arcsec: 0.3
          bandwidth_hz: 2.0
        rate:
          orders: [1, 2, 16]
          ripple_ppm: [8.0, 5.0, 50.0]
          phase_deg: [0.0, 30.0, 180.0]
          mean_error_ppm: 0.5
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
    settle_position_tol_deg: 0.005   # 18": above the few-arcsec resolver/tracking error
    settle_rate_tol_deg_s: 0.01      # above the rate ripple (63 ppm x 40 deg/s = 2.5e-3 deg/s)
    survey:
      latitude_deg: 48.26675
      gravity: 9.80745
