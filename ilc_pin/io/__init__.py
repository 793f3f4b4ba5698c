"""Measured data in and out: logs of trials played on a robot.

- `measured`: CSV / NPZ / bag logs -> `MeasuredLog`; `rosbag`: ROS 1/2 bags and MCAP;
- `alignment`: a log put on the learning grid (start, delay, resampling); `signals`: the
  numpy spline, filter and correlation tools it uses;
- `logwriters`: logs written (for robot programs and tests); `recording`: the recorded-trial
  stand-in; `npy`: numeric `.npy` files given in a config.
"""
