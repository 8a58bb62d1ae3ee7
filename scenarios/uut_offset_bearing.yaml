# Issue 17, the acentric UUT's mechanism b alone: the moment of the 1 kg UUT 0.1 m along
# x_t1 of uut_offset.yaml (m g r = 0.98 N m, about each bearing's centre) tilts each
# gimbal's bearing elastically by M / K_tilt (ASSUMED K_tilt = 1e7, 1e7, 5e6 N m/rad,
# precision rotary-table bearings; bearing centres -0.8, 0, -0.15 m along the axes): an axis
# error the resolver does not see (0.02-0.04"). No servo error, no foundation rocking
# (environment off). Same IMU and schedule as ideal.yaml.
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
      servo: false                   # mechanism b only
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
