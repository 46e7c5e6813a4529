# Parameters of the segmenter node (cropweed_ros.ros.node), with their defaults.
# Mirrors cropweed_ros/ros/params.py:SegmenterParams (test/ros/test_params.py checks it).
# Use: ros2 run cropweed_ros segmenter --ros-args --params-file config/segmenter.yaml
/**/segmenter:
  ros__parameters:
    # model artifact (.pt); empty = the model shipped with the package
    model_path: ""
    # torch device: cpu, cuda or cuda:N
    device: "cpu"
    # torch intra-op threads [1, 64]
    threads: 1
    # inference precision: fp32 (exact), bf16 (autocast; CPU with AMX or GPU), fp16 (GPU only); see cropweed bench --paths [fp32 | bf16 | fp16]
    precision: "fp32"
    # inference path: auto (fused on the CPU, TorchScript on a GPU, eager for bf16/fp16), fused, script or eager; see cropweed bench --paths [auto | fused | script | eager]
    backend: "auto"
    # camera height above the ground (m) [0.05, 10]
    camera_height: 0.85
    # camera optical centre forward of base_link (m) [-10, 10]
    camera_x: 0.0
    # camera optical centre left of base_link (m) [-10, 10]
    camera_y: 0.0
    # yaw of the image 'up' direction from the robot's forward axis (rad) [-3.14159, 3.14159]
    camera_yaw: 0.0
    # rgbn: one 4-channel image topic + camera_info; separate: rgb + nir topics [rgbn | separate]
    input_mode: "rgbn"
    # topic name: 4-channel image (rgba8 with NIR as alpha, bgra8, 8UC4)
    image_topic: "/camera/rgbn/image_raw"
    # topic name: CameraInfo of the 4-channel image
    camera_info_topic: "/camera/rgbn/camera_info"
    # topic name: colour image (rgb8/bgr8) in separate mode
    rgb_topic: "/camera/jai/rgb/image"
    # topic name: NIR image (mono8) in separate mode
    nir_topic: "/camera/jai/nir/image"
    # topic name: CameraInfo of the colour image in separate mode
    rgb_camera_info_topic: "/camera/jai/rgb/camera_info"
    # topic name: nav_msgs/Odometry
    odom_topic: "/odom"
    # frame of the published weed targets (the odometry frame)
    odom_frame: "odom"
    # input QoS reliability (policy latest; lockstep is always reliable) [reliable | best_effort]
    qos_reliability: "reliable"
    # input QoS history depth (policy latest; lockstep keeps all) [1, 1000]
    qos_depth: 5
    # max stamp difference of an rgb/nir pair (s) [0, 1]
    pair_tolerance: 0.005
    # images with more pixels (width x height) are rejected as too_large before any processing [1, 1073741824]
    max_image_pixels: 12582912
    # keyframe selection: allowed footprint overlap (fraction) [0, 0.9]
    overlap_margin: 0.0
    # minimum weed area to report as a target (m^2) [0, 1]
    min_target_area: 0.00005
    # weeds closer than this to a crop are flagged near_crop (m) [0, 1]
    safety_distance: 0.02
    # do not publish weeds flagged near_crop as targets
    withhold_near_crop: true
    # policy latest: frames older than this (node clock - stamp, s) get a mask but no targets [0, 60]
    max_latency: 0.5
    # lockstep: wait up to this long for odometry past the image stamp (s) [0, 10]
    odom_wait: 3.5
    # publish ~/overlay (computed only while subscribed)
    publish_overlay: true
    # latest: live, newest frame wins, older pending frames dropped; lockstep: replay, every frame in order (KEEP_ALL, RELIABLE) [latest | lockstep]
    policy: "latest"
    # period of /diagnostics (s) [0.1, 60]
    diagnostics_period: 1.0
    # sliding window of the diagnostics level (s): ERROR when frames come in and none is processed, or most input is bad; WARN on any bad input or drop [0.5, 3600]
    diagnostics_window: 10.0
    # WARN in /diagnostics when frames are processed slower than this (Hz); 0 = no check [0, 1000]
    min_rate: 0.0
    # WARN in /diagnostics when no camera image has arrived for this long (s); 0 = no check [0, 3600]
    stall_timeout_s: 3.0
