# The real lab (docs/real-lab.md): `labtwin run` starts only the
# ACUTROL3000 driver, the calibration and the recorder, at wall time, on your own ROS domain
# (ROS_DOMAIN_ID of the shell), and expects your IMU driver to publish sensor_msgs/Imu on
# `imu_topic`. Check every value marked CHECK against your lab before the first run.
labtwin_run:
  ros__parameters:
    graph: real_lab
    imu_topic: /imu/data  # CHECK: your IMU driver's topic (remapped to /imu/data inside)
/**:
  ros__parameters:
    use_sim_time: false
acutrol_driver:
  ros__parameters:
    # CHECK: the controller's real-time computer (fixed 192.168.53.1 on its own subnet,
    # TCP port 9878; the reply framing is ASSUMED line-terminated, docs/acl-dialect.md), or a GPIB
    # resource such as GPIB0::1::INSTR where a GPIB library is installed.
    resource: TCPIP0::192.168.53.1::9878::SOCKET
    axis_map: [1, 2, 3]  # CHECK (ASSUMED): controller axis numbers of outer, middle, inner
    poll_rate_hz: 100.0
    reply_timeout_s: 1.0
calibration_node:
  ros__parameters:
    schedule: six_rate_six_position
    rate_deg_s: 40.0  # CHECK: within the controller's rate limit (the driver refuses more)
    rate_turns: 10
    static_window_s: 10.0
    settle_hold_s: 1.0
    imu_rate_hz: 0.0  # 0: measured from the stamps; else your IMU's nominal rate
    stream_qos: auto  # match whatever QoS your drivers offer
    stall_timeout_s: 10.0
    survey:
      latitude_deg: 48.26675  # CHECK: your lab's surveyed latitude and gravity
      gravity: 9.80745
    uut:
      mount_rpy_deg: [0.0, 0.0, 0.0]  # CHECK: how the UUT sits in the inner gimbal
      lever_arm_m: [0.0, 0.0, 0.0]
recorder_node:
  ros__parameters:
    stream_qos: auto
