"""Topic and service names of the node graph and what the recorder writes
(docs/topics-and-qos.md). Pure, so the bag readers share them without importing rclpy."""

CLOCK = "/clock"
GROUND_MOTION = "/lab/ground_motion"
FOUNDATION_STATE = "/lab/foundation_state"
FLOW_CREDIT = "/lab/flow_credit"
JOINT_STATES = "/joint_states"
TRUE_JOINT_STATES = "/turntable/true_joint_states"
TRUE_UUT_MOTION = "/uut/true_motion"
IMU_DATA = "/imu/data"
IMU_INJECTED_ERRORS = "/imu/injected_errors"
CALIBRATION_PROGRESS = "/calibration/progress"
CALIBRATION_RESULT = "/calibration/result"
CALIBRATION_RUN = "/calibration/run"  # lab_interfaces/action/RunCalibration (autostart: false)
# the action's feedback as ROS 2 publishes it (what a live view forwards)
CALIBRATION_FEEDBACK = f"{CALIBRATION_RUN}/_action/feedback"
CALIBRATION_FEEDBACK_TYPE = "lab_interfaces/action/RunCalibration_FeedbackMessage"
DIAGNOSTICS = "/diagnostics"
RECORDER_STATUS = "/recorder/status"  # lab_interfaces/RecorderStatus, latched
# The bag's writer (lab_recorder), by node name: calibration_node's wait_for_recorder waits
# for its subscriptions, not for any subscriber (the live viewer subscribes too).
RECORDER_NODE = "recorder_node"
SRV_MOVE = "/turntable/move_axes"
SRV_SPIN = "/turntable/spin_axis"
SRV_STOP = "/turntable/stop"
SRV_STATUS = "/turntable/get_status"

# Everything the recorder writes: topic, type, QoS kind (stream / latched / control).
RECORDED_TOPICS = (
    (CLOCK, "rosgraph_msgs/msg/Clock", "clock"),
    (GROUND_MOTION, "lab_interfaces/msg/SampleBatch", "batch"),
    (FOUNDATION_STATE, "lab_interfaces/msg/SampleBatch", "batch"),
    (TRUE_JOINT_STATES, "lab_interfaces/msg/SampleBatch", "batch"),
    (TRUE_UUT_MOTION, "lab_interfaces/msg/SampleBatch", "batch"),
    (JOINT_STATES, "sensor_msgs/msg/JointState", "sample"),
    (IMU_DATA, "sensor_msgs/msg/Imu", "sample"),
    (IMU_INJECTED_ERRORS, "lab_interfaces/msg/ImuErrors", "latched"),
    (CALIBRATION_PROGRESS, "lab_interfaces/msg/CalibrationProgress", "control"),
    (CALIBRATION_RESULT, "lab_interfaces/msg/CalibrationResult", "latched"),
    (FLOW_CREDIT, "lab_interfaces/msg/FlowCredit", "credit"),
    (DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "control"),  # 1 Hz, every node
)
# What the recorder writes itself (the robot_state_publisher role, labtwin.tf_tree): topic,
# type, latched (TRANSIENT_LOCAL in the bag's QoS metadata). Not subscribed to.
ROBOT_DESCRIPTION = "/robot_description"
TF = "/tf"
TF_STATIC = "/tf_static"
DERIVED_TOPICS = (
    (ROBOT_DESCRIPTION, "std_msgs/msg/String", True),
    (TF_STATIC, "tf2_msgs/msg/TFMessage", True),
    (TF, "tf2_msgs/msg/TFMessage", False),  # from /joint_states at recorder_node.tf_rate_hz
)
TOPIC_TYPES = {t: type_name for t, type_name, _ in RECORDED_TOPICS}
SAMPLE_TOPICS = tuple(t for t, _, kind in RECORDED_TOPICS if kind == "sample")
BATCH_TOPICS = tuple(t for t, _, kind in RECORDED_TOPICS if kind == "batch")
