format: armcal-calibration
format_version: 1
setup: eye-to-hand
T_base_camera:
  matrix:
  - [-0.489237258326, 0.465926379082, -0.737264887501, 1.252014911349]
  - [0.872150733809, 0.261314454936, -0.413603497516, 0.548773056773]
  - [-5.0807752e-05, -0.845356353804, -0.534202800911, 0.951181572016]
  - [0.0, 0.0, 0.0, 1.0]
  translation_m: [1.252014911, 0.548773057, 0.951181572]
  quaternion_xyzw: [-0.442620347, -0.755770222, 0.416449277, 0.243861844]
  rotation_vector_rad: [-1.208955784, -2.064281019, 1.137473154]
  rpy_rad: [-2.13436076, 5.0808e-05, 2.082011313]
  parent_frame: base
  child_frame: camera_optical_frame
  ur_pose: p[1.252015, 0.548773, 0.951182, -1.208956, -2.064281, 1.137473]
  ros_static_transform_publisher: 1.252015 0.548773 0.951182 -0.442620 -0.755770 0.416449 0.243862 base
    camera_optical_frame
T_tcp_board:
  matrix:
  - [0.999193472208, -0.034016838613, -0.021336817649, -0.097228432649]
  - [-0.033737877216, -0.999342206377, 0.013300759157, 0.065908705737]
  - [-0.021775232204, -0.012570172791, -0.999683865039, 0.008785940829]
  - [0.0, 0.0, 0.0, 1.0]
  translation_m: [-0.097228433, 0.065908706, 0.008785941]
  quaternion_xyzw: [-0.999777418, 0.01694245, 0.010780412, 0.006469173]
  rotation_vector_rad: [-3.128023291, 0.053008177, 0.033728887]
  rpy_rad: [-3.129019168, 0.021776953, -0.033752287]
  parent_frame: tool0_controller
  child_frame: calibration_board
  ur_pose: p[-0.097228, 0.065909, 0.008786, -3.128023, 0.053008, 0.033729]
  ros_static_transform_publisher: -0.097228 0.065909 0.008786 -0.999777 0.016942 0.010780 0.006469 tool0_controller
    calibration_board
frame_names: {base: base, flange: tool0, tcp: tool0_controller, camera_link: camera_link, camera_optical: camera_optical_frame,
  board: calibration_board, camera_link_to_optical: null}
tcp_offset:
  ur_pose: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]
  source: the session's frame records (all 30 frames agree)
ros_transforms:
  T_base_camera_optical:
    parent_frame: base
    child_frame: camera_optical_frame
    translation_m: [1.252014911, 0.548773057, 0.951181572]
    quaternion_xyzw: [-0.442620347, -0.755770222, 0.416449277, 0.243861844]
    rpy_rad: [-2.13436076, 5.0808e-05, 2.082011313]
    meaning: 'the camera optical frame (OpenCV, REP 103 optical: x right, y down, z forward) in the robot
      base'
  T_flange_board:
    parent_frame: tool0
    child_frame: calibration_board
    translation_m: [-0.097228433, 0.065908706, 0.058785941]
    quaternion_xyzw: [-0.999777418, 0.01694245, 0.010780412, 0.006469173]
    rpy_rad: [-3.129019168, 0.021776953, -0.033752287]
    meaning: the board (origin at its first inner corner) in the flange frame
  T_tcp_board:
    parent_frame: tool0_controller
    child_frame: calibration_board
    translation_m: [-0.097228433, 0.065908706, 0.008785941]
    quaternion_xyzw: [-0.999777418, 0.01694245, 0.010780412, 0.006469173]
    rpy_rad: [-3.129019168, 0.021776953, -0.033752287]
    meaning: the board (origin at its first inner corner) in the tcp frame
conventions: {camera: 'camera optical frame (OpenCV, REP 103 optical: x right, y down, z forward)', rpy_rad: 'roll,
    pitch, yaw in rad about the fixed parent axes x, y, z (ROS fixed-axis XYZ, as tf2 setRPY and URDF
    rpy): R = Rz(yaw) Ry(pitch) Rx(roll)', rotation_vector_rad: 'axis times angle (UR rx, ry, rz), not
    roll-pitch-yaw', quaternion_xyzw: 'Hamilton (x, y, z, w), w >= 0'}
cell: {robot: sim, camera: sim}
square_size: 0.02565292
square_size_fixed: false
intrinsics:
  image_width: 1280
  image_height: 720
  camera_name: camera
  camera_matrix:
    rows: 3
    cols: 3
    data: [1850.1418967107065, 0.0, 641.4350468044503, 0.0, 1850.906903918532, 358.48758923026963, 0.0,
      0.0, 1.0]
  distortion_model: plumb_bob
  distortion_coefficients:
    rows: 1
    cols: 5
    data: [-0.091863616760818, 0.11303621706224233, 0.0004377470304674008, -0.0002767169256597049, -0.041]
  rectification_matrix:
    rows: 3
    cols: 3
    data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  projection_matrix:
    rows: 3
    cols: 4
    data: [1832.4100416612034, 0.0, 641.2768915991585, 0.0, 0.0, 1844.7504303644146, 358.57401087537636,
      0.0, 0.0, 0.0, 1.0, 0.0]
intrinsics_source: given with the session, then refined jointly with the hand-eye solve
intrinsics_given:
  image_width: 1280
  image_height: 720
  camera_name: camera
  camera_matrix:
    rows: 3
    cols: 3
    data: [1868.5, 0.0, 644.5, 0.0, 1869.3, 355.8, 0.0, 0.0, 1.0]
  distortion_model: plumb_bob
  distortion_coefficients:
    rows: 1
    cols: 5
    data: [-0.09, 0.105, 0.0004, -0.0003, -0.041]
  rectification_matrix:
    rows: 3
    cols: 3
    data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  projection_matrix:
    rows: 3
    cols: 4
    data: [1851.1032730138443, 0.0, 644.3776744141802, 0.0, 0.0, 1863.3145317840883, 355.8611175650372,
      0.0, 0.0, 0.0, 1.0, 0.0]
intrinsics_change: {fx_percent: -0.9825, fy_percent: -0.984, cx_px: -3.065, cy_px: 2.688}
square_size_prior: {nominal_mm: 25.0, tolerance: 0.01, solved_mm: 25.65292, solved_minus_nominal_percent: 2.6117}
uncertainty:
  T_base_camera:
    translation_std_mm: [1.6126, 1.9665, 1.8658]
    rotation_std_deg: [0.09727, 0.09705, 0.09797]
    axes: base frame
    matrix_std:
    - [0.00117356, 0.00126412, 0.00109509, 0.00159884]
    - [0.00065832, 0.00122925, 0.00130503, 0.00199641]
    - [0.00153032, 0.00072834, 0.00115253, 0.00185574]
    - [0.0, 0.0, 0.0, 0.0]
  T_tcp_board:
    translation_std_mm: [1.0226, 1.0218, 1.0302]
    rotation_std_deg: [0.09682, 0.09707, 0.0973]
    axes: tcp frame
    matrix_std:
    - [4.414e-05, 0.00110684, 0.00109498, 0.00102017]
    - [0.00110602, 4.414e-05, 0.00170227, 0.00103467]
    - [0.00109586, 0.00170095, 3.282e-05, 0.00103874]
    - [0.0, 0.0, 0.0, 0.0]
  square_size_std_mm: 0.00821
  method: bootstrap
  measures: 'bootstrap over whole frames: sampling error from corner noise and the arm''s pose errors
    (frames resampled with replacement, each solved by one Gauss-Newton step from the solution with the
    same cost, priors and rejections); plus the arm''s common-mode floor (1 mm / 0.0964 deg per axis:
    the arm''s kinematic error is smooth in the pose and shared by nearby poses, so part of it moves the
    calibration with it and no data from this arm can see it; taken as the larger of its preset accuracy
    and the level the frames show, its angle at least its position part over the work area''s distance
    from the base (joint offsets turn what they move), and turned about the work area, so that a camera
    far from it inherits the arm''s angular error times the distance)'
  n_resamples: 20
  n_failed: 0
  seed: 0
uncertainty_jacobian:
  T_base_camera:
    translation_std_mm: [1.6098, 1.9471, 1.85]
    rotation_std_deg: [0.09684, 0.09699, 0.09701]
    axes: base frame
    matrix_std:
    - [0.00116719, 0.00127622, 0.00109406, 0.00158923]
    - [0.00065479, 0.00119059, 0.00130186, 0.00190499]
    - [0.00150322, 0.00073385, 0.00116128, 0.00186995]
    - [0.0, 0.0, 0.0, 0.0]
  T_tcp_board:
    translation_std_mm: [1.0111, 1.0204, 1.0241]
    rotation_std_deg: [0.09674, 0.09677, 0.09671]
    axes: tcp frame
    matrix_std:
    - [4.445e-05, 0.0010897, 0.00108956, 0.00101631]
    - [0.00108853, 4.332e-05, 0.00167221, 0.00104266]
    - [0.00108798, 0.00167304, 3.147e-05, 0.00103164]
    - [0.0, 0.0, 0.0, 0.0]
  square_size_std_mm: 0.0055
  method: jacobian
  measures: 'linearised covariance from the Jacobian at the solution: sampling error from corner noise
    and the arm''s pose errors under the noise model, the square-size and intrinsics priors included;
    plus the arm''s common-mode floor (1 mm / 0.0964 deg per axis: the arm''s kinematic error is smooth
    in the pose and shared by nearby poses, so part of it moves the calibration with it and no data from
    this arm can see it; taken as the larger of its preset accuracy and the level the frames show, its
    angle at least its position part over the work area''s distance from the base (joint offsets turn
    what they move), and turned about the work area, so that a camera far from it inherits the arm''s
    angular error times the distance)'
robot_error: {model: ur, preset_translation_mm: 1.0, preset_rotation_deg: 0.05, estimated_from_frames: true,
  translation_mm: 0.3717, rotation_deg: 0.035199, floor_translation_mm: 1.0, floor_rotation_deg: 0.096368,
  max_correction_mm: 1.0998, max_correction_deg: 0.10552, meaning: 'per-axis standard deviation of a reported
    tool pose; the floor (its part beyond the arm''s repeatability, shared by nearby poses) is added to
    the error bars'}
residuals:
  rms_px: 0.01737
  rms_px_is: 'in sample: after the solve''s per-frame robot pose corrections, over 1619 of 1620 corners
    of the used frames'
  n_corners_used: 1619
  n_corners_total: 1620
  rms_reported_poses_px: 0.9668
  corner_sigma_px: 0.01232
  per_frame_rms_px: {f0001: 0.0146, f0002: 0.0145, f0003: 0.0145, f0004: 0.0146, f0005: 0.0158, f0006: 0.0148,
    f0007: 0.0148, f0008: 0.0141, f0009: 0.0353, f0010: 0.0124, f0011: 0.0133, f0012: 0.0174, f0013: 0.0124,
    f0014: 0.0129, f0015: 0.0159, f0016: 0.0258, f0017: 0.0188, f0018: 0.0138, f0019: 0.0173, f0020: 0.0185,
    f0021: 0.0132, f0022: 0.0178, f0023: 0.0129, f0024: 0.0149, f0025: 0.0143, f0026: 0.0143, f0027: 0.0142,
    f0028: 0.0125, f0029: 0.0336, f0030: 0.0152}
cross_validation:
  folds: 5
  held_out_rms_px: 1.15649
  held_out_rms_mm: 0.67821
  in_sample_rms_px: 0.01737
  per_fold_held_out_rms_px: [1.38352, 0.91184, 1.13343, 1.1689, 1.13614]
  per_frame_held_out_rms_px: {f0001: 1.3862, f0003: 1.5887, f0005: 1.244, f0008: 1.4666, f0010: 1.8246,
    f0019: 0.1078, f0006: 1.0577, f0012: 0.3738, f0020: 1.6388, f0026: 0.3753, f0028: 0.1843, f0029: 0.9326,
    f0004: 1.0775, f0013: 1.0905, f0017: 1.1745, f0018: 0.9027, f0025: 1.1528, f0027: 1.3544, f0002: 0.9246,
    f0015: 1.4058, f0021: 1.5439, f0022: 1.0993, f0024: 0.7563, f0030: 1.0966, f0007: 1.0781, f0009: 1.3624,
    f0011: 1.2426, f0014: 0.9272, f0016: 1.3212, f0023: 0.7597}
  failed_folds: []
  measures: reprojection error of frames left out of the solve, predicted from their reported robot poses
    (px; mm at the board)
frames:
  used: [f0001, f0002, f0003, f0004, f0005, f0006, f0007, f0008, f0009, f0010, f0011, f0012, f0013, f0014,
    f0015, f0016, f0017, f0018, f0019, f0020, f0021, f0022, f0023, f0024, f0025, f0026, f0027, f0028,
    f0029, f0030]
  rejected: []
  not_detected: []
  rejected_points:
  - {frame: f0015, corner: 8, reason: residual 0.16 px (6.9 sigma > 6)}
robot_pose_corrections:
  f0001:
    translation_mm: [0.4922, -0.3942, 0.3774]
    rotation_deg: [0.04715, 0.02971, -0.00721]
  f0002:
    translation_mm: [0.3822, -0.3461, 0.4498]
    rotation_deg: [0.06067, 0.04846, -0.01313]
  f0003:
    translation_mm: [0.6138, -0.4312, 0.3371]
    rotation_deg: [0.06761, 0.03597, 0.00055]
  f0004:
    translation_mm: [0.388, -0.3613, 0.4775]
    rotation_deg: [0.06087, 0.01966, 0.00797]
  f0005:
    translation_mm: [0.452, -0.4197, 0.3993]
    rotation_deg: [0.06407, 0.02433, -0.01808]
  f0006:
    translation_mm: [0.4052, -0.2511, 0.4597]
    rotation_deg: [0.05905, 0.02558, 0.0156]
  f0007:
    translation_mm: [0.2629, -0.212, 0.537]
    rotation_deg: [0.04222, 0.06269, 0.00794]
  f0008:
    translation_mm: [-0.0647, -0.8116, 0.13]
    rotation_deg: [-0.06267, 0.06985, 0.03244]
  f0009:
    translation_mm: [0.2937, -0.835, -0.4197]
    rotation_deg: [-0.07977, -0.01029, 0.0683]
  f0010:
    translation_mm: [0.3301, -0.94, -0.4657]
    rotation_deg: [-0.04947, -0.00887, 0.07745]
  f0011:
    translation_mm: [-0.5451, -0.0472, -0.022]
    rotation_deg: [0.022, -0.03183, 0.00388]
  f0012:
    translation_mm: [0.1396, -0.0036, -0.0955]
    rotation_deg: [-0.01377, -0.00079, -0.04043]
  f0013:
    translation_mm: [-0.2117, 0.4915, -0.1688]
    rotation_deg: [-0.03787, -0.0151, -0.01436]
  f0014:
    translation_mm: [-0.0296, 0.4718, -0.1043]
    rotation_deg: [0.00583, -0.01987, 0.01418]
  f0015:
    translation_mm: [-0.3213, 0.3858, -0.0455]
    rotation_deg: [-0.00911, -0.01224, 0.0089]
  f0016:
    translation_mm: [-0.58, -0.1388, -0.0371]
    rotation_deg: [-0.00391, -0.03604, -0.00804]
  f0017:
    translation_mm: [0.3333, 0.3189, -0.2226]
    rotation_deg: [-0.02015, -0.02094, -0.00675]
  f0018:
    translation_mm: [-0.3964, 0.3189, 0.0274]
    rotation_deg: [0.05432, -0.00857, 0.00519]
  f0019:
    translation_mm: [-0.0529, 0.15, -0.0342]
    rotation_deg: [-0.02938, -0.00581, -0.03013]
  f0020:
    translation_mm: [0.3066, 0.5307, -0.274]
    rotation_deg: [-0.03733, 0.00448, -0.00166]
  f0021:
    translation_mm: [-0.417, 0.5046, -0.1244]
    rotation_deg: [-0.02856, -0.01949, -0.00126]
  f0022:
    translation_mm: [-0.3109, 0.2037, -0.0969]
    rotation_deg: [-0.04461, -0.02362, -0.0253]
  f0023:
    translation_mm: [-0.3535, 0.1607, -0.1993]
    rotation_deg: [0.05479, -0.00018, 0.02725]
  f0024:
    translation_mm: [-0.2936, 0.3324, -0.0733]
    rotation_deg: [-0.0275, -0.01188, -0.03966]
  f0025:
    translation_mm: [-0.582, 0.009, 0.0522]
    rotation_deg: [0.00968, -0.0261, 0.00673]
  f0026:
    translation_mm: [-0.023, 0.2708, -0.3548]
    rotation_deg: [-0.03804, -0.02447, -0.03026]
  f0027:
    translation_mm: [0.3066, 0.4373, -0.2443]
    rotation_deg: [-0.02697, -0.01342, -0.00604]
  f0028:
    translation_mm: [-0.0818, 0.0784, -0.1423]
    rotation_deg: [-0.01479, -0.0004, -0.04765]
  f0029:
    translation_mm: [-0.0138, 0.3059, -0.0927]
    rotation_deg: [-0.02739, -0.01435, 0.00473]
  f0030:
    translation_mm: [-0.4231, 0.2173, -0.034]
    rotation_deg: [0.00301, -0.01646, 0.00886]
solver:
  converged: true
  message: '`ftol` termination condition is satisfied.'
  cost: robust
  initial_method: DANIILIDIS
  initial_cost: 544.578663
  final_cost: 544.576539
  iterations: 25
  robot_sigma_translation_mm: 0.3717
  robot_sigma_rotation_deg: 0.035199
  moved_from_closed_form_start_mm: 15.1618
  moved_from_closed_form_start_deg: 0.09863
  robot_pose_model: {chosen: pose corrections, held_out_corrections_px: 1.1565, held_out_reported_px: 1.1302}
  options:
    cost: robust
    fix_square_size: false
    square_size_tolerance: null
    refine_intrinsics: true
    intrinsics_prior: {focal_relative: 0.015, principal_fraction_of_width: 0.01, radial: 0.05, tangential: 0.002,
      higher: 0.05}
    refine_k3: false
    robot_model: ur
    robot_sigma_translation_m: 0.001
    robot_sigma_rotation_rad: 0.0008726646259971648
    estimate_robot_sigma: true
    corner_sigma_px: null
    loss: huber
    loss_scale: 3.0
    frame_outlier_threshold: 3.0
    point_outlier_threshold: 6.0
    max_rejected_fraction: 0.34
    max_rejected_corner_fraction: 0.05
    max_rejected_corners_per_frame: 0.1
    trim_fraction: 0.2
    max_nfev: 100
  observability:
    n_frames: 30
    max_rotation_deg: 78.499
    axis_spread_deg: 89.942
    condition_number: 905.1
    weak_parameters: []
    notes: []
easy_handeye:
  eye_on_hand: false
  robot_base_frame: base
  tracking_base_frame: camera_optical_frame
  transformation: {x: 1.252014911, y: 0.548773057, z: 0.951181572, qx: -0.442620347, qy: -0.755770222,
    qz: 0.416449277, qw: 0.243861844}
  parameters: {namespace: /armcal_eye_on_base/, move_group_namespace: /, move_group: manipulator, eye_on_hand: false,
    robot_base_frame: base, robot_effector_frame: tool0, tracking_base_frame: camera_optical_frame, tracking_marker_frame: calibration_board,
    freehand_robot_movement: true}
warnings: ['the frames pull the square size to 25.6529 mm, +2.61% from the nominal 25.0000 mm (beyond
    its 1.00% tolerance); against the nominal size that moves the camera by 24.5 mm: measure the board
    and set square_size (or square_size_tolerance) in the board file', 'frames left out of the solve are
    predicted to 1.16 px RMS, 67 times the in-sample 0.02 px (which is after the solve''s per-frame pose
    corrections; with the poses as reported the fit is 0.97 px): the arm''s pose errors, not the corners,
    limit this calibration; judge it by validation on fresh poses']
inputs:
  session: /tmp/olddemo/session
  session_id: 1222e90e16e646c3a469b4a7c48cbe29
  session_content_hash: 112fcdbb6f0fbc8fb099d849a85da20d9e19617746a4c2ab60d567dea3e67041
  detector_settings: 309530aee18e
  seed: 0
  bootstrap_resamples: 20
  nominal_square_size_mm: 25.0
  software: {armcal: 0.1.0, python: 3.11.7, numpy: 2.4.6, scipy: 1.17.1, opencv: 5.1.0, ur_rtde: 1.6.5}
  board:
    type: checkerboard
    inner_corners: [9, 6]
    square_size: 0.025
  image_size: [1280, 720]
  frames_seen:
  - frame: f0001
    image_sha256: 27e12ec1f6456f477a442b7cdddf2b69028323753f7aaa40d3c78d9c70c31dd2
    pixels_sha256: f305385c9e921999727ef0d7e142761fba12228b98963de4f5b036faa9b52547
    dhash: fff1ddddddf9ffff
    tcp_pose: [0.450019402, 0.099985218, 0.40001187, 0.627734648, 1.172197933, 1.852719716]
  - frame: f0002
    image_sha256: c35fa58ce9e490a28fe3db271b275edde034f28ef4ebd93c5d9d8e0d1183dbc0
    pixels_sha256: 65c362a4d17ad9d02b1b8e3b29195c30292b98548c0627def59d4c501875be6c
    dhash: ffe1c9dddde9fbff
    tcp_pose: [0.490024201, 0.100005178, 0.400004519, 0.724420457, 1.343740428, 1.762442823]
  - frame: f0003
    image_sha256: 0d78612f3b18b71a69060e692305fcdd8e2bee4263cfa5a2b3359eb9e3b1c398
    pixels_sha256: c952f5b659c08c0e60d6ef346b914fb24389a9aaddaadaf3f55c4fd269cb51dc
    dhash: fff9ededededfdff
    tcp_pose: [0.45001367, 0.139995259, 0.400034805, 0.529145489, 0.997062501, 1.929890956]
  - frame: f0004
    image_sha256: faf9f2171080cdcbe48b92e273408a9438c66299ea78a28d6d72f5291c4b11d1
    pixels_sha256: a09fe89d7ea681a7be8c1acc8e18976eb5c83bdcb9d15975b0bc10c0e917748d
    dhash: e1ddddddf9f9ffff
    tcp_pose: [0.449986711, 0.100008368, 0.439995919, 0.473055898, 1.284102963, 1.938189487]
  - frame: f0005
    image_sha256: a0d1f1e24dc245631ca357c9fcec7697571625e60b54b4d0ea25517a0636f27d
    pixels_sha256: 3380dc2a3ce3a7ae69b452f8e1766b9d41bc096a8faa7a9b6ce4c5d067d60b12
    dhash: eff9dddde9f9ffff
    tcp_pose: [0.421701082, 0.071715592, 0.400024943, 0.77290146, 1.057477899, 1.759423435]
  - frame: f0006
    image_sha256: 5d302c7a3334d659e6795897645b1a45768979bd9355376a1b7237d7c60e5f7f
    pixels_sha256: 3d61564e513c7ba9ed8a72c331be7a1c1af54a765566191d23261290a6339282
    dhash: fff1edededf1ffff
    tcp_pose: [0.407890983, 0.128930571, 0.395310693, 0.332393193, 1.526614629, 1.974632371]
  - frame: f0007
    image_sha256: 7192510960df882593636feca33b472c7c0ff41c40cc15527831d941f873c076
    pixels_sha256: 79e732bf90b1483e48d9ea1282e554c1d3bfefd9b1c953960bc454cc6300d69b
    dhash: fff3edede5e5f9ff
    tcp_pose: [0.490623931, 0.16408261, 0.410790139, 0.269561764, 1.563712718, 1.792821581]
  - frame: f0008
    image_sha256: 4b589a11adc91ef7dda4dae219fdb86a78538f1a56dc4a9d7137a512a568ff49
    pixels_sha256: 253fea2ac61f7333749029b9dd1c57115deea60386e33bf4465100d374027353
    dhash: ffffe7dbdbdbf3ff
    tcp_pose: [0.416507472, 0.012984631, 0.277545447, 0.254432576, 1.585510274, 1.823020674]
  - frame: f0009
    image_sha256: 3189a6269cdf9c02e793b8fb9e0c988831c6ee413c972d4ac7bcb6b83300afb8
    pixels_sha256: dcbefa823ac93ee94ff0e7d65a69a85de5367daf9cdd2ca27d15a2e185e75dab
    dhash: ffffe7f9dbcbf3fb
    tcp_pose: [0.36617394, 0.025282188, 0.24629872, 0.26581363, 1.025731732, 1.803504307]
  - frame: f0010
    image_sha256: 6c63a3b6891590a14487778b2b178063989d631686fc65ec84626adb86e9de3d
    pixels_sha256: 6046df0059ec20bb23fb99ff3fee6ad45ec4e972de2d1d6475cee4f4f98e1c13
    dhash: fffffffff1ede9e9
    tcp_pose: [0.437316825, 0.090795781, 0.210037165, 0.339257521, 1.004802349, 1.96462137]
  - frame: f0011
    image_sha256: a72de51a41d8b9e55217f7ebd6831b6e81dd1a285011f389826bcd456b7c3ed0
    pixels_sha256: 1007b9c8f7e8b5e15cd4c55f90960d6abc4c9d07d1d8ce17b6bdad78d8478591
    dhash: fffefcfbfbfafcff
    tcp_pose: [0.28236358, 0.254848959, 0.312221098, 1.335916757, 0.842585587, 1.904713886]
  - frame: f0012
    image_sha256: a0bd1960e257e9a06cab24d3427ebe7b7d8939a4f91d589cbeaec2c6edac836d
    pixels_sha256: d2bb96a96071344bbfa45dd2c6432f2a4178161a69058528ba58dff10da581a9
    dhash: ef8f6f67274f9f7f
    tcp_pose: [0.636561582, 0.001519139, 0.464979128, 0.278489999, 1.440692895, 2.371501531]
  - frame: f0013
    image_sha256: 1c1903d32057c21f867b6eabaac80684d27ba4af9e3d085217700503c5c9cb66
    pixels_sha256: c9014e557a29b47d070fd69eba8e91be29cce1a9cc88ebcfa2f3350c4da07137
    dhash: 8f6f4f5fdfffffff
    tcp_pose: [0.478497196, -0.192605632, 0.424928562, 0.734770361, 0.979378992, 1.3526594]
  - frame: f0014
    image_sha256: 064bf92f71d702ee4df577f7db68bb56b0618857b9216fbe6bf5da39a30d3b5f
    pixels_sha256: d05470716d04cc0f1b5bb60e23762b44ead56cb41a23cf77e839b9a84849fb75
    dhash: fffffffffff7f3fb
    tcp_pose: [0.552659671, 0.344072496, 0.378464125, 1.21349901, 1.358063749, 1.578815732]
  - frame: f0015
    image_sha256: 9f081dac0462f5d4a06e9985942e5727f0772f565598446d3046d17534c4a31d
    pixels_sha256: 43757c7d3a0f62844d0db3d77082d963537863b301f98700157a889c317cec72
    dhash: ffc7d1d9d9c9ebfb
    tcp_pose: [0.608213368, 0.140156738, 0.452239913, 0.945843942, 1.119557969, 1.318540587]
  - frame: f0016
    image_sha256: d6e68ddc06bb36950663abb2ca05ae1a7d558e89b22af0048f074f0ad7c44b33
    pixels_sha256: 6497a10eb901a89b9ab9c0ccd594367a2a43997653e1e7c470fe1e8610538bb7
    dhash: fffef9f9fbfef9ff
    tcp_pose: [0.29483137, 0.245812557, 0.347815216, 0.926407045, 0.447073651, 1.998551746]
  - frame: f0017
    image_sha256: e3773a00e45842e5ee1379406a05df8d36f35daec5033494d3a0e3ed12228adf
    pixels_sha256: 797a5226a48533a239e2627359e4b2f8ad7f9c7fb7bc9b96d43e07411bc21819
    dhash: dfcfafafa7cf9fff
    tcp_pose: [0.470021381, -0.12800757, 0.321788371, 1.381465551, 0.607789971, 1.96485562]
  - frame: f0018
    image_sha256: 8b980b66a4a1b158324d3030e96be2a9cb31b8232521090cf3cff5d02ca5c9c8
    pixels_sha256: 5c6aecec93614d192439c13a8805e24ffa2150514cef7e125d2624c436b5b18a
    dhash: fffffcfbfbfdffff
    tcp_pose: [0.298344392, 0.295788252, 0.328284115, 1.051363661, 1.393104506, 1.239524519]
  - frame: f0019
    image_sha256: 431a0caf5c3b76ce95fb75673ccec7c6173875870761e721c31d9785703c0a30
    pixels_sha256: f078f9be283017882cb971df2a6c8345daf4ede65139cab227d1fc46d40448e7
    dhash: 3fa757773747e7ff
    tcp_pose: [0.634804078, 0.007756927, 0.468266536, 0.256436483, 0.980498848, 1.979854538]
  - frame: f0020
    image_sha256: 3de1296337d22fdabbf9a2fe2f9b704cc2b2c1108a14fcdfcf25b72248143cf8
    pixels_sha256: 07984716954223d9f8a3f8965a648fbf81f3f50c16bebcdd857e8c3eb2a26130
    dhash: fdf9f4e4ecebf7ff
    tcp_pose: [0.512882544, 0.192549668, 0.445892833, 0.997634441, 1.83929902, 2.075239995]
  - frame: f0021
    image_sha256: b422a626ab9f9923c792b9967ade791c9c0b0bd8f84c6e5785c5755f90e9b222
    pixels_sha256: 81f65cfb9eca2e5376309ac0732b3fc3fc8977d5bd18b69eeda6440458e5e448
    dhash: bfcf672fafcfcfff
    tcp_pose: [0.565627785, -0.070446536, 0.425712846, 0.776680528, 1.143755669, 1.207129497]
  - frame: f0022
    image_sha256: 9cf4c9fa860fdeb5a27f391387a1ca69365fc776f1f48704c124c2fb63259f09
    pixels_sha256: 2012c310dd31416a64ac56a76df364bcf6f1c0285c658d6fd46077533c3c5d5e
    dhash: efe7dbd9c9cbf3fb
    tcp_pose: [0.562025566, 0.143095101, 0.440517786, -0.204779114, 1.154420735, 1.816290095]
  - frame: f0023
    image_sha256: b61ad25db062008c48d05b06e3e4d2aca307bae6395cf89be47b2da424b8f804
    pixels_sha256: 6a0b808927bc7dda6e959187f57ed7984f3c52cc108e20298a49b1e6c5a5e676
    dhash: fffffcfbfbfeffff
    tcp_pose: [0.232888854, 0.233195583, 0.286727713, 0.799295587, 1.723046102, 1.532432492]
  - frame: f0024
    image_sha256: 44d97ba10a66c5afd39dbf9c41010a8782f46cc832e962389ce28248f14c843a
    pixels_sha256: 78085c68487e3f943ffa581e4c45f870aee6e54dd76aecc984f91d7517a4ce9e
    dhash: fffffffff9edede9
    tcp_pose: [0.380499138, 0.070313186, 0.166333557, 0.601910712, 0.888154701, 2.016933715]
  - frame: f0025
    image_sha256: f06f283b3e9edb7b44e81ce3d4b6ec6951e10ad31a1e0e55dbfe20387348aed8
    pixels_sha256: 0c9f078ea8223d28947d995bf44621b0683f01a88cf935201184715b64da13fb
    dhash: fffffff9f9f9ffff
    tcp_pose: [0.362470469, 0.315817347, 0.364051822, 0.78855272, 0.923192805, 1.688555349]
  - frame: f0026
    image_sha256: 86b5769383441034b301f7ae177c6e1010600b8ab554d890de48a2365dc0329c
    pixels_sha256: abc842ef459a2c6cb556bf0755afa5287ed44ff71c0b5c79306ed38fa7bd7a2a
    dhash: ffe7fbebebfbfbff
    tcp_pose: [0.301722638, 0.031050379, 0.282053279, -0.143978387, 1.217909324, 1.984888032]
  - frame: f0027
    image_sha256: a9da78a824b0f6fa32dd0ab71474e72ba86e417331fb6248847f729bda946db5
    pixels_sha256: 0c58724d43114c9832ac468b8b3504ac07c8b50bfc52ccf811579cd5863bc579
    dhash: ffdf8f2f6fcf9fff
    tcp_pose: [0.544255625, -0.113021161, 0.352079052, 1.435724261, 0.891942336, 1.77910908]
  - frame: f0028
    image_sha256: 457d612678a31aa0ae2da53a5a64c06666289ed0efa0115e4b574cddaf10c404
    pixels_sha256: 605177fe46423aa88dcf2d2f0cceb6ca332bbc4edda4afb5873849fa1fb88f89
    dhash: ffff8f6f6f2fafff
    tcp_pose: [0.544030832, -0.114481312, 0.320710103, 0.22894711, 0.930926336, 1.983054932]
  - frame: f0029
    image_sha256: a36e8600e0f06981612db829f1f37975b4c32945042b43d56a4c14d6c9db099a
    pixels_sha256: b5b31f74929c4e66f834bbe166b3b7a2d5e60bea259822c5acc69e591ebb61ab
    dhash: fde4e6eee6e9f7ff
    tcp_pose: [0.527505763, 0.201209325, 0.484765527, 0.601580531, 1.175891246, 2.214190945]
  - frame: f0030
    image_sha256: ee36cddad592c3f902daebec42775238eb152b57396679a2730846a911695162
    pixels_sha256: db8e9b65c0b5b84b32a371b23988a4ec39f2c09ba91c21533710dd35f2392e12
    dhash: e7d3cbdbcbf3f3ff
    tcp_pose: [0.505756952, 0.064832313, 0.439864664, 0.962383189, 0.83033427, 1.254551423]
