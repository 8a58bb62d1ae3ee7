# The axis-compensating calibration (issue 17): makes the table's three non-orthogonality
# angles (Figure 9a) observable beside the gyro's bias, scale factor and misalignment.
# A tilt of a table axis is fixed in the gimbal that carries it and turns, in the UUT frame,
# with the inner axis angle; a UUT misalignment does not. So the middle axis spins (+/- 40
# deg/s) with the inner axis at 0, 90, 180 and -90 deg (UUT +x, -y, -x, +y along it), then
# the outer axis with the middle axis at 0 and the inner axis at the same four angles (UUT z
# along it), 10 whole turns each (16 x 90 s); then the six static positions (10 s each).
# Use it with calibration_node `estimate_table_axes: true` (labtwin.table_axes); without it,
# it is an ordinary (over-determined) gyro/accelerometer schedule. Equal, step for step and
# bit for bit, to the built-in `axis_compensating` with the default parameters.
# Format: see six_rate_six_position.yaml.
steps:
  - label: "+x rate, middle, inner 0"
    move: {outer: 0, inner: 0}
    spin: {middle: 40}
    average: {turns: 10}
  - label: "-x rate, middle, inner 0"
    move: {outer: 0, inner: 0}
    spin: {middle: -40}
    average: {turns: 10}
  - label: "-y rate, middle, inner 90"
    move: {outer: 0, inner: 90}
    spin: {middle: 40}
    average: {turns: 10}
  - label: "+y rate, middle, inner 90"
    move: {outer: 0, inner: 90}
    spin: {middle: -40}
    average: {turns: 10}
  - label: "-x rate, middle, inner 180"
    move: {outer: 0, inner: 180}
    spin: {middle: 40}
    average: {turns: 10}
  - label: "+x rate, middle, inner 180"
    move: {outer: 0, inner: 180}
    spin: {middle: -40}
    average: {turns: 10}
  - label: "+y rate, middle, inner -90"
    move: {outer: 0, inner: -90}
    spin: {middle: 40}
    average: {turns: 10}
  - label: "-y rate, middle, inner -90"
    move: {outer: 0, inner: -90}
    spin: {middle: -40}
    average: {turns: 10}
  - label: "+z rate, outer, inner 0"
    move: {middle: 0, inner: 0}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-z rate, outer, inner 0"
    move: {middle: 0, inner: 0}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+z rate, outer, inner 90"
    move: {middle: 0, inner: 90}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-z rate, outer, inner 90"
    move: {middle: 0, inner: 90}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+z rate, outer, inner 180"
    move: {middle: 0, inner: 180}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-z rate, outer, inner 180"
    move: {middle: 0, inner: 180}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+z rate, outer, inner -90"
    move: {middle: 0, inner: -90}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-z rate, outer, inner -90"
    move: {middle: 0, inner: -90}
    spin: {outer: -40}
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
