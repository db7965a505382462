# The right camera of data/rigs/catheter_cameras.toml, as ROS camera_calibration writes it.
image_width: 320
image_height: 240
camera_name: right
camera_matrix:
  rows: 3
  cols: 3
  data: [1200.0, 0.0, 159.5, 0.0, 1200.0, 119.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.11, 0.04, -0.0004, 0.0002, 0.0]
