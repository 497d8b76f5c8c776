# An example real cell: a UR arm (ur_rtde) and a V4L2 camera. Copy it, edit it, then run
#   armcal check --config my_cell.yaml
# Units: metres, radians, seconds. Frames: base = the robot base, z up; tcp = the tool pose the
# controller reports (it includes the TCP offset set on the pendant or by setTcp).

# eye-to-hand: static camera, board on the tool. eye-in-hand: camera on the tool, board fixed.
setup: eye-to-hand

# The board (design.md 4.1): a path relative to this file, or the mapping inline.
board: boards/checkerboard_9x6_25mm.yaml

# Camera intrinsics: null (estimated from the captured images), a path to a ROS camera_info
# YAML (design.md 4.2), or that mapping inline.
intrinsics: null

robot:
  driver: ur                 # ur (a Universal Robots controller) or sim
  # Every commanded move is checked against these before anything moves.
  limits:
    workspace_min: [0.15, -0.50, 0.05]   # TCP box corners in the base frame, m
    workspace_max: [0.80, 0.50, 0.80]
    max_speed: 0.25                      # TCP linear speed, m/s
    max_acceleration: 0.5                # TCP linear acceleration, m/s^2
    max_joint_speed: 0.6                 # joint speed, rad/s
    max_joint_acceleration: 1.2          # joint acceleration, rad/s^2
  # After each move: the TCP speed must stay below speed_tol for dwell_s before a frame is taken.
  settle:
    dwell_s: 0.3             # s
    speed_tol: 0.001         # m/s
    timeout_s: 5.0           # s allowed to settle
  # Riding out faults during a capture: a lost arm link is reconnected (the arm stopped first)
  # and an unplugged camera reopened (the arm not moved meanwhile) for up to these budgets;
  # past one the session closes and `armcal capture --resume` continues it.
  recovery:
    arm_retry_budget_s: 30
    camera_retry_budget_s: 30
    retry_backoff_s: 0.5     # first wait, doubling up to retry_backoff_max_s
    retry_backoff_max_s: 2.0
    pose_attempts: 2         # tries of one pose after a recovered fault
  # Where the board is well in view: UR pose [x, y, z, rx, ry, rz] (m, rotation vector rad),
  # as the pendant shows it (with the pendant's mm converted to m).
  start_pose: [0.45, 0.10, 0.40, 0.6277, 1.1722, 1.8527]
  # The UR adapter's own settings (drivers/ur/settings.py, URSettings); only host is required.
  ur:
    host: 192.168.1.10       # the controller's IP address (never contacted by this example)
    frequency: 125.0         # RTDE rate, Hz (125 suits CB3 and e-Series)
    move_deadline_s: 30.0    # default bound on one move, s
    command_timeout_s: 5.0   # bound on each ur_rtde command, s
    connect_timeout_s: 15.0  # bound on opening each RTDE interface, s
    upload_script: true      # let ur_rtde upload its control script
    check_remote_control: true   # refuse to move unless the pendant is in Remote Control

camera:
  driver: v4l2               # v4l2 (a Linux camera through OpenCV) or sim
  # The V4L2 adapter's own settings (drivers/v4l2/settings.py, V4L2Settings); device is required.
  v4l2:
    device: /dev/video0      # the device node (or an index: 0 = /dev/video0)
    fourcc: YUYV             # pixel format; MJPG for high frame rates over USB 2
    width: 1280              # pixels; the driver picks its nearest size, which is read back
    height: 720
    fps: 30.0
    buffer_count: 4          # capture buffers: also how many stale frames a flush may discard
    auto_exposure: false     # manual exposure: brightness must not change between poses
    exposure: 150            # driver units (UVC: 100 us steps, so 15 ms)
    gain: 0                  # driver units
    autofocus: false         # a fixed focus: autofocus changes the intrinsics
    focus: 0                 # driver units
    auto_white_balance: false
    white_balance_temperature: 4600   # kelvin
    grab_timeout_s: 2.0      # s to wait for the first frame when opening
    strict: [fourcc, width, height]   # read-back mismatches that are errors, not warnings

# Sections for later steps, kept as written: the pose plan and the validation thresholds.
# plan: {}
# validation: {}
