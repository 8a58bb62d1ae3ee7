# Twenty-four static positions: the 24 orientations of the cube's rotation group, i.e. each
# UUT axis up and down at the four headings outer = 0, 90, 180, 270 deg. Gravity sees each
# +/- axis four times (rank 4, D^T D = diag(24, 8g^2, 8g^2, 8g^2)); the headings turn a tilt
# of the table base and the outer axis' errors through the UUT frame so that their first-order
# effect averages out. Equal to the built-in `twenty_four_position` with static_window_s 10.
steps:
  - label: "+z up @0"
    move: {outer: 0, middle: 0, inner: 0}
    average: {seconds: 10}
  - label: "-z up @0"
    move: {outer: 0, middle: 180, inner: 0}
    average: {seconds: 10}
  - label: "+x up @0"
    move: {outer: 0, middle: 90, inner: 90}
    average: {seconds: 10}
  - label: "-x up @0"
    move: {outer: 0, middle: 90, inner: -90}
    average: {seconds: 10}
  - label: "+y up @0"
    move: {outer: 0, middle: 90, inner: 0}
    average: {seconds: 10}
  - label: "-y up @0"
    move: {outer: 0, middle: 90, inner: 180}
    average: {seconds: 10}
  - label: "+z up @90"
    move: {outer: 90, middle: 0, inner: 0}
    average: {seconds: 10}
  - label: "-z up @90"
    move: {outer: 90, middle: 180, inner: 0}
    average: {seconds: 10}
  - label: "+x up @90"
    move: {outer: 90, middle: 90, inner: 90}
    average: {seconds: 10}
  - label: "-x up @90"
    move: {outer: 90, middle: 90, inner: -90}
    average: {seconds: 10}
  - label: "+y up @90"
    move: {outer: 90, middle: 90, inner: 0}
    average: {seconds: 10}
  - label: "-y up @90"
    move: {outer: 90, middle: 90, inner: 180}
    average: {seconds: 10}
  - label: "+z up @180"
    move: {outer: 180, middle: 0, inner: 0}
    average: {seconds: 10}
  - label: "-z up @180"
    move: {outer: 180, middle: 180, inner: 0}
    average: {seconds: 10}
  - label: "+x up @180"
    move: {outer: 180, middle: 90, inner: 90}
    average: {seconds: 10}
  - label: "-x up @180"
    move: {outer: 180, middle: 90, inner: -90}
    average: {seconds: 10}
  - label: "+y up @180"
    move: {outer: 180, middle: 90, inner: 0}
    average: {seconds: 10}
  - label: "-y up @180"
    move: {outer: 180, middle: 90, inner: 180}
    average: {seconds: 10}
  - label: "+z up @270"
    move: {outer: 270, middle: 0, inner: 0}
    average: {seconds: 10}
  - label: "-z up @270"
    move: {outer: 270, middle: 180, inner: 0}
    average: {seconds: 10}
  - label: "+x up @270"
    move: {outer: 270, middle: 90, inner: 90}
    average: {seconds: 10}
  - label: "-x up @270"
    move: {outer: 270, middle: 90, inner: -90}
    average: {seconds: 10}
  - label: "+y up @270"
    move: {outer: 270, middle: 90, inner: 0}
    average: {seconds: 10}
  - label: "-y up @270"
    move: {outer: 270, middle: 90, inner: 180}
    average: {seconds: 10}
