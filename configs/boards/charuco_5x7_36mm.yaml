# The ChArUco board of the ROS-Industrial ABB dataset (rct_abb_charuco_eye_to_hand), design.md 4.1.
type: charuco
squares: [5, 7]          # columns, rows of squares (4 x 6 inner corners)
square_size: 0.036195    # metres
marker_size: 0.018256    # metres, side of one ArUco marker
dictionary: DICT_6X6_250
