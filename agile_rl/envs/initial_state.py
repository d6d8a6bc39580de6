"""Start states of an episode: the range presets of SPEC section 2 and their sampler.

Both the composer task and `BatchedGateEnv` draw start states with
`draw_start_state`, from one `numpy.random.RandomState` per simulation, so a
simulation seeded s starts every episode where a composer environment seeded s
starts it.
"""

import dataclasses

import numpy as np

DRONE_NOMINAL_POSITION = np.array([0.0, 0.0, 3.0])
"""Nominal drone start, world frame [m]; the drone starts level, body x along
world x, at rest."""
TARGET_POSITION = np.array([4.0, 0.0, 3.0])
"""Hover point behind the gate, world frame [m]."""


@dataclasses.dataclass(frozen=True)
class StartRanges:
  """Uniform ranges of the start state, as offsets added to the nominal values.

  gate_angle: initial hinge angle theta0 [rad] (nominal 0), the gate released
    from rest; drone_x, drone_y, drone_z: offsets of the drone's start position
    from DRONE_NOMINAL_POSITION [m].
  """
  gate_angle: tuple
  drone_x: tuple
  drone_y: tuple
  drone_z: tuple

  @property
  def drone_low(self):
    return np.array([self.drone_x[0], self.drone_y[0], self.drone_z[0]])

  @property
  def drone_high(self):
    return np.array([self.drone_x[1], self.drone_y[1], self.drone_z[1]])


RANGES = {
    # Thesis table 3.3: the training distribution.
    "train": StartRanges(gate_angle=(-np.pi / 2, np.pi / 2), drone_x=(-3.0, 1.0),
                         drone_y=(-1.0, 1.0), drone_z=(-1.5, 0.5)),
    # Thesis table 4.2: the wider generalisation ranges.
    "test": StartRanges(gate_angle=(-np.pi / 2, np.pi / 2), drone_x=(-4.0, 1.5),
                        drone_y=(-2.0, 2.0), drone_z=(-2.0, 2.0)),
}


def start_ranges(ranges):
  """The `StartRanges` of a preset name ("train" or "test"), or a `StartRanges` as is."""
  if isinstance(ranges, StartRanges):
    return ranges
  if ranges not in RANGES:
    raise ValueError(
        f"ranges={ranges!r} is not a preset; allowed values: "
        f"{', '.join(repr(name) for name in RANGES)} (or a StartRanges)")
  return RANGES[ranges]


def draw_start_state(random_state, ranges, gate_angle=None):
  """Draws one episode's start state.

  Args:
    random_state: the simulation's `numpy.random.RandomState`.
    ranges: a `StartRanges`.
    gate_angle: the simulation's kept gate angle [rad] in the two-stage training
      scheme, or None to draw a new one (the first episode, and every episode
      in evaluation).

  Returns:
    (drone_position, gate_angle): world-frame drone position [m], shape (3,),
    and the initial hinge angle [rad]. The gate angle is drawn before the
    drone's position, so a kept angle only skips that first draw.
  """
  if gate_angle is None:
    gate_angle = random_state.uniform(*ranges.gate_angle)
  offset = random_state.uniform(ranges.drone_low, ranges.drone_high)
  return DRONE_NOMINAL_POSITION + offset, float(gate_angle)
