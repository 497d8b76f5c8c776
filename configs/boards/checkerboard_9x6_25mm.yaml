# A printed checkerboard (design.md 4.1): 10 x 7 squares, so 9 x 6 inner corners.
type: checkerboard
inner_corners: [9, 6]   # columns, rows of inner corners
square_size: 0.025      # metres, as measured by the user (the solver refines it)
