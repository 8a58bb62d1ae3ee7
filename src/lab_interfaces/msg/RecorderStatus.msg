# What the recorder has written so far (latched, /recorder/status): the topics of which the
# bag holds at least one message. At wall time the calibration's first command waits until
# it lists /imu/data and /joint_states, so the bag holds both streams from before it.
string[] streams
