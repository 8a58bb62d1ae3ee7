# A 2-hour static recording through the whole graph: six positions x 20 min with a
# tactical-grade IMU (noise on), so the bag is also the Allan-deviation recording
# (`labtwin allan RUN/bag`). bench/long_run_rss.py runs it and reports each node's memory.
/**:
  ros__parameters:
    use_sim_time: true
    sample_rate_hz: 400.0
    seed: 0
lab_env_node:
  ros__parameters:
    batch_size: 400
imu_node:
  ros__parameters:
    frame_id: uut
    grade: tactical
calibration_node:
  ros__parameters:
    schedule: six_position
    static_window_s: 1200.0
