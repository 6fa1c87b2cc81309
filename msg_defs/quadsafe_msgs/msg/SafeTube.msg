# A safe tube: the chain of axis-aligned boxes grown by the modified RRT
# (thesis Ch. 3) in the obstacle map inflated by the certified tracking-error
# bound L_p. Consecutive boxes overlap; the Bezier trajectory keeps each
# segment's control points inside its box (convex-hull property).
#
# Frame: every box is expressed in header.frame_id (the world/mocap frame,
# z up, ENU). centers[i] and half_sizes[i] describe box i; both arrays have
# the same length.

std_msgs/Header header

# Box centres [m], in header.frame_id.
geometry_msgs/Point[] centers

# Box half-extents along the frame's x, y, z axes [m]; every component > 0.
geometry_msgs/Vector3[] half_sizes

# Margin the obstacles were inflated by when the tube was grown [m]
# (the position bound L_p of (4.58) the tube was certified for).
float64 margin
