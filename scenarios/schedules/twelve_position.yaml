# Twelve static positions: the 12 edges of the cube. Each pose tilts two UUT axes 45 deg
# from the vertical (gravity split equally, all four sign combinations of each pair).
# sum f = 0 and sum f f^T = 4 g^2 I: bias, scale factor and misalignment are all determined
# and uncorrelated. Equal to the built-in `twelve_position` with static_window_s 10.
# Up direction in the UUT frame: [sin(inner) sin(middle), cos(inner) sin(middle), cos(middle)].
steps:
  - label: "+x+y up"
    move: {outer: 0, middle: 90, inner: 45}
    average: {seconds: 10}
  - label: "-x+y up"
    move: {outer: 0, middle: 90, inner: -45}
    average: {seconds: 10}
  - label: "+x-y up"
    move: {outer: 0, middle: 90, inner: 135}
    average: {seconds: 10}
  - label: "-x-y up"
    move: {outer: 0, middle: 90, inner: -135}
    average: {seconds: 10}
  - label: "+x+z up"
    move: {outer: 0, middle: 45, inner: 90}
    average: {seconds: 10}
  - label: "+x-z up"
    move: {outer: 0, middle: 135, inner: 90}
    average: {seconds: 10}
  - label: "-x+z up"
    move: {outer: 0, middle: 45, inner: -90}
    average: {seconds: 10}
  - label: "-x-z up"
    move: {outer: 0, middle: 135, inner: -90}
    average: {seconds: 10}
  - label: "+y+z up"
    move: {outer: 0, middle: 45, inner: 0}
    average: {seconds: 10}
  - label: "+y-z up"
    move: {outer: 0, middle: 135, inner: 0}
    average: {seconds: 10}
  - label: "-y+z up"
    move: {outer: 0, middle: 45, inner: 180}
    average: {seconds: 10}
  - label: "-y-z up"
    move: {outer: 0, middle: 135, inner: 180}
    average: {seconds: 10}
