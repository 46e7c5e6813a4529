image_width: 648
image_height: 483
camera_name: driver_rgb
camera_matrix:
  rows: 3
  cols: 3
  data: [1075.01843, 0.0, 324.36455, 0.0, 1075.01843, 240.090317, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [1075.01843, 0.0, 324.36455, 0.0, 0.0, 1075.01843, 240.090317, 0.0, 0.0, 0.0,
    1.0, 0.0]
