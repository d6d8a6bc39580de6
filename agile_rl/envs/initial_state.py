"""Start states of an episode: the range presets of SPEC section 2 and their sampler.

Both the composer task and `BatchedGateEnv` draw start states with
`draw_start_states`, from one `numpy.random.RandomState` per simulation, so a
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
  close_start_share, close_start_depth: beyond the thesis, for training only:
    a share in [0, 1) of the starts whose x is drawn from the close_start_depth
    metres of drone_x nearest the gate (its upper end) instead of the whole
    range; the rest are uniform over drone_x as before. 0 (the presets): x is
    uniform. The draw stays one uniform number per start (mapped through the
    mixture's inverse distribution), so a share of 0 draws what it always did.
  """
  gate_angle: tuple
  drone_x: tuple
  drone_y: tuple
  drone_z: tuple
  close_start_share: float = 0.0
  close_start_depth: float = 1.0

  def __post_init__(self):
    if not 0.0 <= self.close_start_share < 1.0:
      raise ValueError(f"close_start_share={self.close_start_share!r}; "
                       "allowed values: [0, 1)")
    if not self.close_start_depth > 0.0:
      raise ValueError(f"close_start_depth={self.close_start_depth!r}; "
                       "allowed values: > 0 [m]")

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


def draw_start_states(random_states, ranges, kept_gate_angles=None):
  """Draws one episode's start state for each of several simulations.

  Args:
    random_states: one `numpy.random.RandomState` per simulation.
    ranges: a `StartRanges`.
    kept_gate_angles: per simulation, its kept gate angle [rad] in the
      two-stage training scheme, or NaN to draw a new one (the first episode,
      and every episode in evaluation); None: draw all.

  Returns:
    (drone_positions, gate_angles): world-frame drone positions [m], (n, 3),
    and initial hinge angles [rad], (n,). Each simulation draws from its own
    random state, gate angle first (unless kept), then x, y, z offsets, so its
    starts do not depend on the other simulations of its batch.
  """
  n = len(random_states)
  kept = (np.full(n, np.nan) if kept_gate_angles is None
          else np.asarray(kept_gate_angles, dtype=float))
  draw_angle = np.isnan(kept)
  unit = np.empty((n, 4))
  # The loop only draws raw uniforms; the maps to the ranges are vectorised.
  for i, random_state in enumerate(random_states):
    if draw_angle[i]:
      unit[i] = random_state.random_sample(4)
    else:
      unit[i, 1:] = random_state.random_sample(3)
  low, high = ranges.gate_angle
  angles = np.where(draw_angle, low + (high - low) * unit[:, 0], kept)
  offsets = ranges.drone_low + (ranges.drone_high - ranges.drone_low) * unit[:, 1:]
  if ranges.close_start_share > 0:
    offsets[:, 0] = _close_start_x(unit[:, 1], ranges)
  return DRONE_NOMINAL_POSITION + offsets, angles


def _close_start_x(unit, ranges):
  """x offsets [m] from uniform numbers through the inverse distribution of
  the mixture: (1 - share) uniform over drone_x, share uniform over its last
  close_start_depth metres (the whole range if it is shorter)."""
  low, high = ranges.drone_x
  length = high - low
  depth = min(ranges.close_start_depth, length)
  share = ranges.close_start_share
  if length <= 0:  # a fixed x
    return np.full_like(unit, low)
  # Below high - depth only the uniform part has mass; above it both.
  knee = (1.0 - share) * (length - depth) / length
  density_near = (1.0 - share) / length + share / depth
  return np.where(unit <= knee,
                  low + unit * length / (1.0 - share),
                  high - depth + (unit - knee) / density_near)
