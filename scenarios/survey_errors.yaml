# Laboratory survey errors (paper section 4; issue 4), each TRUE minus SURVEYED:
# - the true table base is tilted 1" about East (spirit-level accuracy) and rotated 10"
#   about the plumb line (north alignment error, ASSUMED value);
# - the surveyed latitude is 110 m south of the truth: 1/1000 deg (earth.latitude_error
#   gives 0.000989 deg at the site);
# - the surveyed gravity is 1e-4 m/s^2 (~10 ppm) low.
# The true lab is turntable_node.lab.*, the surveyed lab calibration_node.survey.*.
# The deflection of the vertical is left out here (both sides 0; EGM2008 would be
# lab.deflection_arcsec: [-2.70, -0.97]).
# Same IMU and schedule as ideal.yaml.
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
      levelling_error_arcsec: [1.0, 0.0]   # about E, about N
      north_error_arcsec: 10.0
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
      latitude_deg: 48.26576083   # true 48.26675 minus 0.00098917 deg (110 m position error)
      gravity: 9.80735            # true 9.80745 minus 1e-4 m/s^2
