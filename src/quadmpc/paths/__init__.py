"""The user's own paths: minimum-snap waypoint courses and recorded paths from a file.

Each kind is a :class:`~quadmpc.trajectories.Trajectory` registered in
:data:`quadmpc.trajectories.TRAJECTORIES` (``[trajectory] kind = "waypoints"`` or ``"file"``).
"""

