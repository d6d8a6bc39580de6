"""The task's mirror symmetry, y -> -y, as sign flips of the network inputs
and outputs (beyond the thesis).

The scene is its own mirror image in the world x-z plane: the hinge axis is
world x, so the ring swings in the y-z plane and a start angle theta0 mirrors
to -theta0; the drone's start ranges in y, the target (4, 0, 3) and the ring's
24 segments are symmetric about y = 0; and the Crazyflie's X frame is its own
mirror image once rotors 1 <-> 2 and 3 <-> 4 swap, which negates the roll and
yaw torques of SPEC's rotor map and keeps the thrust and the pitch torque. In
CTBR terms: mirrored body rates command the mirrored flight.

With S = diag(1, -1, 1) a world vector v mirrors to S v; an angular velocity
is a pseudovector, so the body rates (p, q, r) mirror to (-p, q, -r); a
rotation R mirrors to S R S, the quaternion (w, x, y, z) to (w, -x, y, -z).
The signs below apply these to OBSERVATION_LAYOUT, the CTBR action and
`networks.PRIVILEGED_KEYS`; `tests/test_symmetry.py` checks them against
mirrored flights in the physics.
"""

MIRROR_OBSERVATION_SIGNS = (
    1.0, -1.0, 1.0,        # drone position [m, world]
    1.0, -1.0, 1.0, -1.0,  # orientation quaternion w x y z
    1.0, -1.0, 1.0,        # gate centre - drone position [m, world]
    1.0, -1.0, 1.0,        # drone linear velocity [m/s, world]
    -1.0, 1.0, -1.0,       # body rates p q r [rad/s, body]
    1.0, -1.0, 1.0,        # gate centre linear velocity [m/s, world]
)

MIRROR_ACTION_SIGNS = (1.0, -1.0, 1.0, -1.0)
"""Collective thrust, roll rate, pitch rate, yaw rate (the CTBR action)."""

MIRROR_PRIVILEGED_SIGNS = (1.0, -1.0, -1.0)
"""Gate bonus paid (0/1), gate hinge angle [rad], its rate [rad/s]: the hinge
axis is world x, so the mirror turns the ring's angle about it to its negative."""
