"""Parameters of recorder_node (pure)."""

from labtwin.params import SUBSCRIPTION_QOS, Param

SCHEMA = {
    "bag_path": Param("str", "bag", "rosbag2 directory to create (MCAP storage)"),
    "credit_window_s": Param("float", 4.0, "sim time the clock may run ahead of the recording",
                             0.01, 3600.0),
    "drain_timeout_s": Param("float", 10.0, "wall time to wait for the tail after end of stream",
                             0.1, 600.0),
    "batch_topic_depth": Param("int", 200, "queue depth of the batched streams", 10, 100000),
    "sample_topic_depth": Param("int", 4000, "queue depth of the per-sample streams", 10,
                                1000000),
    "discovery_timeout_s": Param("float", 10.0, "wall time to wait for a publisher on every "
                                 "stream topic before granting the first credit", 0.0, 600.0),
    "flush_period_s": Param("float", 0.05, "wall time between flushes of the bag: what a "
                            "killed recorder can lose at most", 0.001, 60.0),
    "stream_qos": Param("str", "auto", "QoS of the /imu/data and /joint_states subscriptions: "
                        "auto adapts to the publishers discovered (as rosbag2 does), else a "
                        "fixed profile", choices=SUBSCRIPTION_QOS),
}
