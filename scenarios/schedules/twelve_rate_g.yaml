# Twelve rate poses that excite the gyro g-sensitivity: each UUT axis up and down, spun about
# the vertical (outer) axis at +40 and -40 deg/s, 10 whole turns each. omega and f lie along the
# same UUT axis with independent signs, so [1, omega, f] has rank 7: use it with
# calibration_node `estimate_g_sensitivity: true`. Equal to the built-in `twelve_rate_g`.
steps:
  - label: "+z up +rate"
    move: {middle: 0, inner: 0}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "+z up -rate"
    move: {middle: 0, inner: 0}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "-z up +rate"
    move: {middle: 180, inner: 0}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-z up -rate"
    move: {middle: 180, inner: 0}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+x up +rate"
    move: {middle: 90, inner: 90}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "+x up -rate"
    move: {middle: 90, inner: 90}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "-x up +rate"
    move: {middle: 90, inner: -90}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-x up -rate"
    move: {middle: 90, inner: -90}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "+y up +rate"
    move: {middle: 90, inner: 0}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "+y up -rate"
    move: {middle: 90, inner: 0}
    spin: {outer: -40}
    average: {turns: 10}
  - label: "-y up +rate"
    move: {middle: 90, inner: 180}
    spin: {outer: 40}
    average: {turns: 10}
  - label: "-y up -rate"
    move: {middle: 90, inner: 180}
    spin: {outer: -40}
    average: {turns: 10}
