# Issue 17: the 5" non-orthogonality lab of non_orthogonality.yaml (paper section 7, Figure
# 9a) calibrated with the axis-compensating schedule (labtwin.schedule.axis_compensating:
# the middle and outer axes spun at four inner angles each, then six static positions) and
# the table's three non-orthogonality angles estimated with the gyro errors
# (calibration_node.estimate_table_axes, labtwin.table_axes): results.yaml gains
# table.non_orthogonality_arcsec. Same IMU as ideal.yaml; the surveyed lab equals the true lab.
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
      non_orthogonality_arcsec: [5.0, 5.0, 5.0]   # outer-middle, middle-inner, inner-outer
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
    schedule: axis_compensating
    estimate_table_axes: true
    rate_deg_s: 40.0
    rate_turns: 10
    static_window_s: 10.0
    survey:
      latitude_deg: 48.26675
      gravity: 9.80745
