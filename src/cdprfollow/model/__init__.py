"""The robot model: poses, CDPR geometry and kinematics, statics, tensions, robots."""
