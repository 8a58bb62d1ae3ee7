"""Parameters of viewer_node (pure)."""

from lab_recorder.schema import SCHEMA as RECORDER_SCHEMA
from labtwin.params import Param

# The AC3350's TF as the bag has it: the recorder's UUT mount and URDF (labtwin run copies
# the recorder's values, so the live view and the bag show one table).
ROBOT_PARAMETERS = ("uut.mount_rpy_deg", "uut.lever_arm_m", "robot_description_file")

SCHEMA = {
    "host": Param("str", "127.0.0.1", "address the Foxglove WebSocket server listens on "
                  "(loopback: only this machine can watch)"),
    "port": Param("int", 8765, "port of the Foxglove WebSocket server (0 = any free port; the "
                  "log says which: `serving ws://HOST:PORT`)", 0, 65535),
    "tf_rate_hz": Param("float", 30.0, "most /tf and /joint_states sent per second of wall "
                        "time (Hz; the newest joint state once per 1/rate, whatever the sample "
                        "rate and the run's speed)", 0.1, 1000.0),
    "imu_rate_hz": Param("float", 100.0, "most /imu/data sent per second of wall time (Hz; "
                         "the newest sample once per 1/rate)", 0.1, 1000.0),
    **{name: RECORDER_SCHEMA[name] for name in ROBOT_PARAMETERS},
}
