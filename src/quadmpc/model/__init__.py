"""The vehicle's model: parameters, state indices, the rigid-body equations the
controllers, observer and EKF share, the mixer, rotations, linearization."""
