# The twin behind its controller's protocol, at wall time (docs/real-lab.md):
# turntable_node serves ACL on 127.0.0.1:9878 instead of its ROS services and
# /joint_states, acutrol_driver talks to it exactly as it talks to a real ACUTROL3000 and
# publishes the joint states it polls, imu_node sends like a real IMU driver (its own rate,
# a drifting clock, host-timer bursts). No clock master: no environment at wall time.
# A short schedule: about 45 s of wall time.
/**:
  ros__parameters:
    use_sim_time: false
    sample_rate_hz: 400.0  # the twin's truth grid (/uut/true_motion), not a driver's rate
    seed: 0
turntable_node:
  ros__parameters:
    wall_batch_size: 4  # the true motion every 10 ms: the IMU sends promptly
    acl_server:
      enabled: true
      port: 9878
imu_node:
  ros__parameters:
    hardware:
      enabled: true
      rate_hz: 250.0
      phase: 0.5
      clock_drift_ppm: 50.0
      stamp_jitter_s: 5.0e-5
    gyro:
      bias: [1.0e-5, -2.0e-5, 3.0e-5]
      scale_factor: [1.0e-4, -2.0e-4, 3.0e-4]
      misalignment: [0.0, 1.0e-4, -2.0e-4, 3.0e-4, 0.0, -1.0e-4, 2.0e-4, -3.0e-4, 0.0]
    accel:
      bias: [1.0e-3, -2.0e-3, 3.0e-3]
      scale_factor: [2.0e-4, -1.0e-4, 5.0e-5]
      misalignment: [0.0, -1.0e-4, 2.0e-4, 1.0e-4, 0.0, -3.0e-4, -2.0e-4, 3.0e-4, 0.0]
acutrol_driver:
  ros__parameters:
    resource: TCPIP0::127.0.0.1::9878::SOCKET
    poll_rate_hz: 100.0
calibration_node:
  ros__parameters:
    # One turn per rate pose: a joint-state stamp that lags the controller's sample by a
    # varying latency (the driver stamps at the reply) shifts the window's end by a fraction
    # of a turn, and the Earth rate no longer cancels over it: 15 deg/h x 1/1000 turn =
    # 0.015 deg/h of gyro bias for a 1 ms lag at 360 deg/s (seen on a loaded host). At
    # 120 deg/s it is 1/3000 turn (0.005 deg/h); a real schedule's 10 turns at 40 deg/s
    # make it 1/90000.
    rate_deg_s: 120.0
    rate_turns: 1
    static_window_s: 0.5
    settle_hold_s: 0.2
    settle_timeout_s: 20.0
    # No gap tuning: a poll the driver makes late and catches up loses nothing, and a
    # window that really lost samples is averaged, or refused and retried, by what the
    # loss could do to its mean (docs/streams.md).
    stall_timeout_s: 5.0  # a silent driver fails the run in seconds, not minutes
