%YAML:1.0
---
# The left camera of data/rigs/catheter_cameras.toml, as OpenCV's calibrateCamera writes it:
# 320 x 240 px, a 16 mm lens on a 1/3" sensor (f = 1200 px), mild barrel distortion.
image_width: 320
image_height: 240
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.2e+03, 0., 1.595e+02, 0., 1.2e+03, 1.195e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.12, 0.05, 5.e-04, -3.e-04, 0. ]
