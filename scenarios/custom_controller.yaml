# Your own controller on the article's spiral: the worked example in examples/simple_pd.py.
# `entry` is a Python file (relative to this scenario file) and a class, or an importable
# 'package.module:Class'; `params` is handed to the class as written.
name: custom_controller
description: "The article's helix flown by a user-supplied controller (examples/simple_pd.py)"
duration_s: 30.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25
controller:
  kind: custom
  entry: "../examples/simple_pd.py:SimplePd"
  params:
    wn: 4.0
    zeta: 0.9
