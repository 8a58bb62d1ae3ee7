# The default calibration as data: the paper's symmetric six-rate gyro schedule (+/- each UUT
# axis at 40 deg/s, 10 whole turns = 90 s averaged per pose, section 7) and six static
# positions (each UUT axis up and down, 10 s each). Equal, step for step and bit for bit, to
# the built-in `six_rate_six_position` with the default parameters (tests/unit/test_schedules.py).
#
# Format (labtwin.schedule.parse_schedule): `steps`, a list; per step
#   label    name of the pose (unique)
#   move     {axis: position deg} for every axis that does not spin (outer, middle, inner)
#   spin     {axis: rate deg/s}, at most one axis: the step is then a rate (gyro) pose
#   average  rate pose: {turns: N} whole turns (the rotating Earth-rate part averages out);
#            static pose: {seconds: T}. Left out: calibration_node rate_turns / static_window_s
#   settle   optional {position_tol_deg, rate_tol_deg_s, hold_s, timeout_s}; each left out
#            is the calibration_node parameter settle_position_tol_deg, ... settle_timeout_s
# Use it with calibration_node `schedule_file: scenarios/schedules/six_rate_six_position.yaml`
# or `labtwin calibrate BAG --schedule scenarios/schedules/six_rate_six_position.yaml`.
steps:
  - label: "+x rate"
    move: {outer: 0, inner: 0}
    spin: {middle: 40}
    average: {turns: 10}
  - label: "-x rate"
    move: {outer: 0, inner: 0}
    spin: {middle: -40}
    average: {turns: 10}
  - label: "+y rate"
    move: {middle: 90, inner: 0}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-y rate"
    move: {middle: 90, inner: 0}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+z rate"
    move: {outer: 0, middle: 0}
    spin: {inner: 40}
    average: {turns: 10}
  - label: "-z rate"
    move: {outer: 0, middle: 0}
    spin: {inner: -40}
    average: {turns: 10}
  - label: "+z up"
    move: {outer: 0, middle: 0, inner: 0}
    average: {seconds: 10}
  - label: "-z up"
    move: {outer: 0, middle: 180, inner: 0}
    average: {seconds: 10}
  - label: "+x up"
    move: {outer: 0, middle: 90, inner: 90}
    average: {seconds: 10}
  - label: "-x up"
    move: {outer: 0, middle: 90, inner: -90}
    average: {seconds: 10}
  - label: "+y up"
    move: {outer: 0, middle: 90, inner: 0}
    average: {seconds: 10}
  - label: "-y up"
    move: {outer: 0, middle: 90, inner: 180}
    average: {seconds: 10}
