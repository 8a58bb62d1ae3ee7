"""Parameters of recorder_node (pure)."""

from typing import Any

from labtwin import schema_entries as entries
from labtwin.params import SUBSCRIPTION_QOS, Param, check_window_fits_queue, credit_window

SCHEMA = {
    "bag_path": Param("str", "bag", "rosbag2 directory to create (MCAP storage)"),
    "credit_window_s": entries.credit_window_s("the recording"),
    "drain_timeout_s": Param("float", 10.0, "wall time to wait for the tail after end of "
                             "stream (s)", 0.1, 600.0,
                             runtime="from the end of stream on (a deadline set keeps its time)"),
    "batch_topic_depth": Param("int", 200, "queue depth of the batched streams", 10, 100000),
    "sample_topic_depth": entries.sample_topic_depth("the per-sample streams"),
    "discovery_timeout_s": Param("float", 10.0, "wall time to wait for a publisher on every "
                                 "stream topic before granting the first credit (s)", 0.0, 600.0,
                                 runtime="at once, while waiting for the publishers"),
    "flush_period_s": Param("float", 0.05, "wall time between flushes of the bag: what a "
                            "killed recorder can lose at most (s)", 0.001, 60.0),
    "stream_qos": Param("str", "auto", "QoS of the /imu/data and /joint_states subscriptions: "
                        "auto adapts to the publishers discovered (as rosbag2 does), else a "
                        "fixed profile", choices=SUBSCRIPTION_QOS),
    # The AC3350 in TF (labtwin.tf_tree): /robot_description, /tf_static, /tf in the bag.
    # 20 Hz: robot_state_publisher's publish_frequency default (its README), enough to view
    # the table; /joint_states themselves are in the bag at their full rate
    "tf_rate_hz": Param("float", 20.0, "rate of the /tf messages written from /joint_states "
                        "(Hz; the first joint state of each 1/rate slot of stamps; 0 = one "
                        "per joint state)", 0.0, 100000.0),
    "uut.mount_rpy_deg": Param("float[]", [0.0, 0.0, 0.0],
                               "UUT orientation in t1 for /tf_static and the URDF: roll, pitch, "
                               "yaw (deg; labtwin run copies turntable_node's, on a real lab "
                               "calibration_node's)", -360.0, 360.0, length=3),
    "uut.lever_arm_m": Param("float[]", [0.0, 0.0, 0.0], "UUT origin in t1 for /tf_static and "
                             "the URDF (m; copied as uut.mount_rpy_deg)", -1.0, 1.0, length=3),
    "robot_description_file": Param("str", "", "URDF published on /robot_description ('' = "
                                    "turntable_node's installed urdf/ac3350.urdf)"),
}


def credit_window_samples(values: dict[str, Any]) -> int:
    """The recorder's credit window in samples (at least one)."""
    return credit_window(values["credit_window_s"], values["sample_rate_hz"])


def validate_extra(values: dict[str, Any]) -> None:
    """In the twin's lockstep (use_sim_time) the credit window must fit the per-sample queues
    (the node refuses it otherwise: labtwin.params.check_window_fits_queue)."""
    if values["use_sim_time"]:
        check_window_fits_queue("recorder_node", credit_window_samples(values),
                                values["sample_topic_depth"])
