"""Reward terms of the thesis (section 3.3), one TorchRL transform each.

Each term is computed from the state after the step, added to ``"reward"``
and written under ``("reward_terms", NAME)`` for logging (0 at reset). The
thesis's three reward functions are compositions (`make_reward`):

    target = r_target
    sparse = r_target + r_gate
    sync   = r_target + r_gate + r_sync

There is no crash penalty: a crash simply ends the reward stream.
"""

import torch
from torchrl.data import Categorical, Unbounded
from torchrl.envs.transforms import Compose, Transform

from agile_rl.envs.crazyflie import COLLISION_RADIUS
from agile_rl.envs.initial_state import TARGET_POSITION
from agile_rl.envs.swinging_gate import HINGE_POSITION, RING_INNER_RADIUS
from agile_rl.transforms.episode_memory import carry_over

TERMS = "reward_terms"
GATE_RADIUS = 0.1
"""Drone-to-gate-centre distance [m] that counts as passing through the gate
(the thesis's traversal criterion)."""
GATE_BONUS = 100.0
"""The one-time gate bonus: two orders of magnitude above a step's terms."""
GATE_BONUS_PAID_KEY = ("gate_bonus", "paid")


def gate_distance(drone_position, gate_position):
  """|p_gate - p_drone| [m], world-frame positions [m] (..., 3) -> (..., 1)."""
  return torch.linalg.vector_norm(gate_position - drone_position, dim=-1,
                                  keepdim=True)


def within_gate(drone_position, gate_position, radius=GATE_RADIUS):
  """True where the drone is within `radius` [m] of the ring centre, (..., 1)."""
  return gate_distance(drone_position, gate_position) <= radius


GATE_PLANE_X = float(HINGE_POSITION[0])
"""x [m, world] of the plane the ring swings in."""


def gate_plane_crossing(drone_before, drone_after, gate_before, gate_after):
  """Where the drone's straight path between two control steps crosses the
  gate plane in +x, and how far from the ring centre: (crossing (..., 1)
  bool, miss (..., 1) [m], the in-plane distance of the crossing point from
  the ring centre, both interpolated to the crossing). Positions [m], world."""
  x0, x1 = drone_before[..., 0:1], drone_after[..., 0:1]
  crossing = (x0 < GATE_PLANE_X) & (x1 >= GATE_PLANE_X)
  fraction = ((GATE_PLANE_X - x0) / (x1 - x0).clamp_min(1e-12)).clamp(0, 1)
  drone = drone_before + fraction * (drone_after - drone_before)
  gate = gate_before + fraction * (gate_after - gate_before)
  miss = torch.linalg.vector_norm((drone - gate)[..., 1:], dim=-1, keepdim=True)
  return crossing, miss


def _inverse_square(x):
  return 1.0 / (1.0 + x * x)


class RewardTerm(Transform):
  """A term added to ``"reward"`` and logged under ``("reward_terms", name)``."""

  name = None

  def __init__(self):
    super().__init__(in_keys=[], out_keys=[])

  def term(self, tensordict, next_tensordict):
    """The term, (..., 1), from the step's state and the next one."""
    raise NotImplementedError

  def _step(self, tensordict, next_tensordict):
    term = self.term(tensordict, next_tensordict)
    reward = next_tensordict.get("reward")
    next_tensordict.set((TERMS, self.name), term.to(reward.dtype))
    next_tensordict.set("reward", reward + term.to(reward.dtype))
    return next_tensordict

  # The base env writes its reward in the dtype of its raw keys.
  def _reset(self, tensordict, tensordict_reset):
    like = tensordict_reset.get(("drone", "position"))
    tensordict_reset.set((TERMS, self.name), torch.zeros(
        (*tensordict_reset.batch_size, 1), dtype=like.dtype, device=like.device))
    return tensordict_reset

  def transform_observation_spec(self, observation_spec):
    like = observation_spec[("drone", "position")]
    observation_spec[(TERMS, self.name)] = Unbounded(
        shape=(*observation_spec.shape, 1), dtype=like.dtype, device=like.device)
    return observation_spec


class TargetReward(RewardTerm):
  """r_target = r_dist + r_dist (r_up + r_spin) (eq. 3.2-3.5), in [0, 3]:

    r_dist = 1 / (1 + d^2),    d = |p_target - p_drone| [m]
    r_up   = 1 / (1 + tilt^2), tilt = 1 - (body z . world z)
    r_spin = 1 / (1 + r^2),    r = yaw body rate [rad/s]
  """

  name = "target"

  def __init__(self, target_position=TARGET_POSITION):
    super().__init__()
    self.register_buffer("target_position",
                         torch.as_tensor(target_position, dtype=torch.float64))

  def term(self, tensordict, next_tensordict):
    position = next_tensordict.get(("drone", "position"))
    w, x, y, z = next_tensordict.get(("drone", "quaternion")).unbind(-1)
    yaw_rate = next_tensordict.get(("drone", "body_rates"))[..., 2:]
    target = self.target_position.to(position.dtype)
    r_dist = _inverse_square(torch.linalg.vector_norm(
        target - position, dim=-1, keepdim=True))
    # body z . world z is the (3, 3) entry of the rotation matrix
    tilt = (2 * (x * x + y * y)).unsqueeze(-1)
    return r_dist + r_dist * (_inverse_square(tilt) + _inverse_square(yaw_rate))


class OneTimeTerm(RewardTerm):
  """A term paid on the first step of an episode that earns it, then never
  again in that episode. Its memory, ``(memory, "paid")``, lives in the
  tensordict and is cleared on (partial) reset. Subclasses define `earned`."""

  memory = None

  @property
  def paid_key(self):
    return (self.memory, "paid")

  def earned(self, tensordict, next_tensordict):
    """(earned (..., 1) bool, amount (..., 1)) of this step."""
    raise NotImplementedError

  def term(self, tensordict, next_tensordict):
    paid = tensordict.get(self.paid_key)
    earned, amount = self.earned(tensordict, next_tensordict)
    next_tensordict.set(self.paid_key, paid | earned)
    return (earned & ~paid) * amount

  def _reset(self, tensordict, tensordict_reset):
    tensordict_reset = super()._reset(tensordict, tensordict_reset)
    fresh = torch.zeros((*tensordict_reset.batch_size, 1), dtype=torch.bool,
                        device=tensordict_reset.device)
    return carry_over(tensordict, tensordict_reset, self.paid_key, fresh)

  def transform_observation_spec(self, observation_spec):
    observation_spec = super().transform_observation_spec(observation_spec)
    observation_spec[self.paid_key] = Categorical(
        2, shape=(*observation_spec.shape, 1), dtype=torch.bool,
        device=observation_spec.device)
    return observation_spec


class GateBonus(OneTimeTerm):
  """r_gate (eq. 3.6-3.7): `bonus` on the first step of an episode with the
  drone within `radius` [m] of the ring centre, once per episode; memory
  ``("gate_bonus", "paid")``."""

  name = "gate"
  memory = GATE_BONUS_PAID_KEY[0]

  def __init__(self, bonus=GATE_BONUS, radius=GATE_RADIUS):
    super().__init__()
    self.bonus = float(bonus)
    self.radius = float(radius)

  def earned(self, tensordict, next_tensordict):
    within = within_gate(next_tensordict.get(("drone", "position")),
                         next_tensordict.get(("gate", "position")), self.radius)
    return within, self.bonus


PASSAGE_OPENING = RING_INNER_RADIUS - COLLISION_RADIUS
"""In-plane distance [m] from the ring centre at which the drone's collision
sphere touches the ring's tube: 0.3 - 0.015 - 0.08 = 0.205 m."""


class GatePassage(OneTimeTerm):
  """r_passage = scale (1 - miss / opening), on the first step of an episode
  whose path crosses the gate plane in +x with the crossing point within
  `opening` [m] of the ring centre (`gate_plane_crossing`), once per episode;
  memory ``("gate_passage", "paid")``. Beyond the thesis (reward
  "sync_passage"): every safe passage is paid, more the nearer the centre, so
  the step from a passage 0.15 m off the centre to one inside the bonus
  sphere (0.1 m) is not one of all or nothing.

  With ``full_speed`` > 0 [m/s] the passage is also paid by its speed through
  the plane, min(1, v_x / full_speed), v_x the drone's world-x velocity
  averaged over the crossing step: the ring swings in the plane at up to
  5.4 m/s, so a slow crossing spends long enough in the ring's reach to be
  hit unless it moves with the ring (run 24c's policy, hit in 59 % of its
  starts, crossed at ~1.2 m/s; seed 0's, at ~4.5 m/s). 0: any speed in full.

  With ``max_speed`` > 0 [m/s] a crossing faster than it earns less,
  clamp(2 - v_x / max_speed, 0, 1) of the amount: nothing from twice
  `max_speed` on. A dash through the ring at 7-8 m/s misses the moving
  opening by more and must brake so hard behind the plane that the drone
  flips (run 49d's path); on that path `max_speed` 5 left the crossings at
  7.5 m/s and cost 8.6 points of success (run 56b, docs/learning.md,
  session 56). 0: no limit.
  """

  name = "passage"
  memory = "gate_passage"

  def __init__(self, scale=GATE_BONUS, opening=PASSAGE_OPENING, full_speed=0.0,
               max_speed=0.0):
    super().__init__()
    self.scale = float(scale)
    self.opening = float(opening)
    self.full_speed = float(full_speed)
    self.max_speed = float(max_speed)
    if not self.max_speed >= 0:
      raise ValueError(f"max_speed={self.max_speed!r}; allowed values: 0 (no limit) "
                       "or > 0 m/s")
    if self.full_speed and self.max_speed and not self.max_speed >= self.full_speed:
      raise ValueError(f"max_speed={self.max_speed!r}; allowed values: 0 (no limit) "
                       f"or >= full_speed ({self.full_speed!r}) m/s")

  def earned(self, tensordict, next_tensordict):
    crossing, miss = gate_plane_crossing(
        tensordict.get(("drone", "position")), next_tensordict.get(("drone", "position")),
        tensordict.get(("gate", "position")), next_tensordict.get(("gate", "position")))
    inside = crossing & (miss < self.opening)
    amount = self.scale * (1 - miss / self.opening).clamp_min(0)
    if self.full_speed > 0 or self.max_speed > 0:
      speed = 0.5 * (tensordict.get(("drone", "linear_velocity"))[..., 0:1]
                     + next_tensordict.get(("drone", "linear_velocity"))[..., 0:1])
      if self.full_speed > 0:
        amount = amount * (speed / self.full_speed).clamp(0, 1)
      if self.max_speed > 0:
        amount = amount * (2 - speed / self.max_speed).clamp(0, 1)
    return inside, amount


class SyncReward(RewardTerm):
  """r_sync = 1 / (1 + (y_gate - y_drone)^2) + 1 / (1 + (z_gate - z_drone)^2)
  (eq. 3.9-3.10), positions in m, world frame: stay in line with the gate."""

  name = "sync"

  def term(self, tensordict, next_tensordict):
    offset = (next_tensordict.get(("gate", "position"))
              - next_tensordict.get(("drone", "position")))
    return _inverse_square(offset[..., 1:2]) + _inverse_square(offset[..., 2:3])


GATE_PROGRESS_SCALE = 10.0
"""Reward per metre of approach to the ring centre in `GateProgress`."""


class PotentialUntilBonus(RewardTerm):
  """scale (phi(before) - phi(after)) for each step until the gate bonus is
  paid, 0 after: an episode's sum is scale (phi_start - phi_bonus), so it
  pays for the state the drone reaches the bonus in, not for a stream that
  the traversal would end. It reads the bonus memory ``("gate_bonus",
  "paid")`` of the step's start, so it pays the step that earns the bonus.
  Subclasses define `phi(tensordict)`, (..., 1)."""

  def __init__(self, scale):
    super().__init__()
    self.scale = float(scale)

  def phi(self, tensordict):
    raise NotImplementedError

  def term(self, tensordict, next_tensordict):
    paid = tensordict.get(GATE_BONUS_PAID_KEY)
    return (~paid) * self.scale * (self.phi(tensordict) - self.phi(next_tensordict))


class GateProgress(PotentialUntilBonus):
  """r_progress = scale (d_before - d_after) until the gate bonus is paid, 0
  after; d = |p_gate - p_drone| [m], the distance to the ring centre before
  and after the step. Beyond the thesis (reward "sync_progress"): a dense pull
  toward the ring centre, the potential -scale d, so an episode's sum is
  scale (d_start - d_end) without the bonus and scale (d_start - d_bonus) with
  it: flying around the gate, or past it outside the bonus sphere, earns
  nothing that flying through its centre does not, and a miss is charged for
  the distance it then puts between drone and gate. (Paying only before the
  gate plane, so that a miss is not charged, let the policy return to flying
  around the ring: run 2f of docs/learning.md.)
  """

  name = "progress"

  def __init__(self, scale=GATE_PROGRESS_SCALE):
    super().__init__(scale)

  def phi(self, tensordict):
    return gate_distance(tensordict.get(("drone", "position")),
                         tensordict.get(("gate", "position")))


VELOCITY_MATCH_SCALE = 10.0
"""Reward per m/s of sideways velocity mismatch removed in `GateVelocityMatch`."""


class GateVelocityMatch(PotentialUntilBonus):
  """r_match = scale (m_before - m_after) until the gate bonus is paid, 0
  after; m = |(v_gate - v_drone)_yz| [m/s], the drone's sideways velocity
  mismatch with the ring centre (world y and z) before and after the step.
  Beyond the thesis (reward "sync_velocity"): the sync terms (eq. 3.9-3.10)
  match positions; run 4b's gate contacts came at 1.5 m/s (median) sideways
  relative to the ring. As a potential (like `GateProgress`) an episode's
  sum is scale (m_start - m_bonus) with the bonus: it pays for arriving at
  the ring moving with it, and, unlike a per-step match term paid until the
  bonus (run 5a), it is no stream that traversal ends. It did not help (run
  5b, docs/learning.md: successful traversals are as fast sideways as the
  hits).
  """

  name = "velocity_match"

  def __init__(self, scale=VELOCITY_MATCH_SCALE):
    super().__init__(scale)

  def phi(self, tensordict):
    mismatch = (tensordict.get(("gate", "linear_velocity"))
                - tensordict.get(("drone", "linear_velocity")))
    return torch.linalg.vector_norm(mismatch[..., 1:], dim=-1, keepdim=True)


def passed_through(next_tensordict):
  """True (..., 1) once the drone has passed through the ring this episode:
  `GateBonus` or `GatePassage` paid by the step's end."""
  return (next_tensordict.get(GATE_BONUS_PAID_KEY)
          | next_tensordict.get((GatePassage.memory, "paid")))


class TargetAfterPassage(TargetReward):
  """r_target (eq. 3.2-3.5) paid only from the step the drone has passed
  through the ring (`GateBonus` or `GatePassage` paid this episode), 0
  before. Beyond the thesis (reward "sync_through"): with r_target paid
  throughout, hovering at the target after flying around the gate earns
  ~4.2 a step (r_target ~3 and the sync terms), a stream worth ~420 at
  gamma 0.99, which a crash ends: attempts at the ring pay only while they
  crash less than ~1 time in 3-4 (docs/learning.md, runs 1 and 6a). Gated,
  the way around earns the sync terms only (<= 2 a step), and the target's
  stream is what passing through buys. Place it after both one-time terms:
  it reads their memories of the step's end.

  `gated` False pays r_target at every step, as `TargetReward`; a training
  loop may switch it (`PPOConfig.curriculum_ghost_target`: while the gate is
  a ghost, the target pulls the drone through the ring).
  """

  name = "target_after_passage"

  def __init__(self, target_position=TARGET_POSITION, gated=True):
    super().__init__(target_position)
    self.gated = bool(gated)

  def term(self, tensordict, next_tensordict):
    r_target = super().term(tensordict, next_tensordict)
    if not self.gated:
      return r_target
    return passed_through(next_tensordict) * r_target


class SyncUntilPassage(SyncReward):
  """r_sync (eq. 3.9-3.10) until the drone has passed through the ring
  (`GateBonus` or `GatePassage` paid this episode), 0 from that step on.
  Beyond the thesis (reward "sync_through_hover"), its own suggestion
  (section 4.3): its sync policy, at the target, "continues to minimize its
  misalignment with the gate center" and does not hover steadily; without
  the term after the passage only r_target is left to fly for. Place it
  after both one-time terms: it reads their memories of the step's end."""

  name = "sync_until_passage"

  def term(self, tensordict, next_tensordict):
    r_sync = super().term(tensordict, next_tensordict)
    return (~passed_through(next_tensordict)) * r_sync


SYNC_MAX = 2.0
"""r_sync's largest value: both of its terms 1, the drone in line with the ring."""


class SyncHeldAfterPassage(SyncReward):
  """r_sync (eq. 3.9-3.10) until the drone has passed through the ring
  (`GateBonus` or `GatePassage` paid this episode), its maximum `SYNC_MAX`
  from that step on. Beyond the thesis (reward "sync_through_held"): like
  `SyncUntilPassage` it stops pulling the hovering drone after the swinging
  ring, but a passage still buys what "sync_through" pays for it (r_target
  and the sync terms' ~2 a step until the episode ends), where switching the
  terms off takes ~2 a step of that price away. Place it after both
  one-time terms: it reads their memories of the step's end.

  `scale_before` [-] multiplies r_sync before the passage (1: as above).
  Below 1 it makes lingering in line with the ring, which never passes,
  worth less against a passage (docs/learning.md 39c: 180 of such an
  episode's discounted 197), while the held maximum after the passage
  stays what a passage buys."""

  name = "sync_held_after_passage"

  def __init__(self, scale_before=1.0):
    super().__init__()
    self.scale_before = check_sync_before_passage(scale_before)

  def term(self, tensordict, next_tensordict):
    r_sync = super().term(tensordict, next_tensordict)
    if self.scale_before != 1.0:
      r_sync = self.scale_before * r_sync
    return r_sync.masked_fill(passed_through(next_tensordict), SYNC_MAX)


def check_sync_before_passage(scale):
  """`scale` as a float in [0, 1], else a ValueError naming the parameter."""
  scale = float(scale)
  if not 0 <= scale <= 1:
    raise ValueError(f"sync_before_passage={scale!r}; allowed values: [0, 1] "
                     "(the factor on r_sync before the passage; 1: unscaled)")
  return scale


REWARDS = {
    "target": (TargetReward,),
    "sparse": (TargetReward, GateBonus),
    "sync": (TargetReward, GateBonus, SyncReward),
    # beyond the thesis: recipes/ppo_sync_plus.py
    "sync_progress": (TargetReward, GateBonus, SyncReward, GateProgress),
    "sync_passage": (TargetReward, GateBonus, SyncReward, GateProgress, GatePassage),
    "sync_velocity": (TargetReward, GateBonus, SyncReward, GateProgress, GatePassage,
                      GateVelocityMatch),
    "sync_through": (GateBonus, SyncReward, GateProgress, GatePassage,
                     TargetAfterPassage),
    "sync_through_hover": (GateBonus, GateProgress, GatePassage, SyncUntilPassage,
                           TargetAfterPassage),
    "sync_through_held": (GateBonus, GateProgress, GatePassage, SyncHeldAfterPassage,
                          TargetAfterPassage),
}


def make_reward(name, gate_bonus=GATE_BONUS, passage_opening=PASSAGE_OPENING,
                passage_full_speed=0.0, sync_before_passage=1.0,
                passage_max_speed=0.0):
  """The reward function `name` as a `Compose` of its terms: the thesis's
  "target", "sparse" or "sync", or beyond the thesis "sync_progress" (sync +
  `GateProgress`), "sync_passage" (sync_progress + `GatePassage`) and
  "sync_velocity" (sync_passage + `GateVelocityMatch`), "sync_through"
  (sync_passage with r_target only after passing through the ring,
  `TargetAfterPassage`) and "sync_through_hover" (sync_through with the
  sync terms only before it, `SyncUntilPassage`) and "sync_through_held"
  (sync_through with the sync terms at their maximum after it,
  `SyncHeldAfterPassage`); `gate_bonus` is the
  one-time bonus of `GateBonus` (the thesis's 100), `passage_opening` [m] the
  miss distance at which `GatePassage` pays nothing (default: where the drone
  touches the ring; the bonus sphere's 0.1 m asks for more precision),
  `passage_full_speed` [m/s] the crossing speed from which it pays in full
  (0: any speed), `passage_max_speed` [m/s] the one above which it pays
  less, nothing from twice it on (0: no limit); `sync_before_passage` [-]
  the factor on r_sync before the passage of `SyncHeldAfterPassage`
  ("sync_through_held" only; 1: none)."""
  if name not in REWARDS:
    raise ValueError(f"reward={name!r}; allowed values: "
                     f"{', '.join(map(repr, REWARDS))}")
  gate_bonus = float(gate_bonus)
  if not gate_bonus >= 0:
    raise ValueError(f"gate_bonus={gate_bonus!r}; allowed values: >= 0")
  passage_opening = float(passage_opening)
  if not 0 < passage_opening <= PASSAGE_OPENING + 1e-9:  # 0.205 as typed
    raise ValueError(f"passage_opening={passage_opening!r}; allowed values: "
                     f"(0, {PASSAGE_OPENING:.3f}] m")
  passage_full_speed = float(passage_full_speed)
  if not passage_full_speed >= 0:
    raise ValueError(f"passage_full_speed={passage_full_speed!r}; allowed "
                     "values: >= 0 m/s (0: any speed in full)")
  passage_max_speed = float(passage_max_speed)
  if not (passage_max_speed == 0 or passage_max_speed >= max(passage_full_speed, 1e-9)):
    raise ValueError(f"passage_max_speed={passage_max_speed!r}; allowed values: 0 "
                     f"(no limit) or > 0 m/s and >= passage_full_speed "
                     f"({passage_full_speed!r})")
  sync_before_passage = check_sync_before_passage(sync_before_passage)
  if sync_before_passage != 1.0 and SyncHeldAfterPassage not in REWARDS[name]:
    raise ValueError(f"sync_before_passage={sync_before_passage!r} needs reward "
                     f"'sync_through_held' (got reward={name!r}); 1.0 for the others")
  def build(term):
    if term is SyncHeldAfterPassage:
      return term(scale_before=sync_before_passage)
    if term is GateBonus:
      return term(gate_bonus)
    if term is GatePassage:
      return term(opening=passage_opening, full_speed=passage_full_speed,
                  max_speed=passage_max_speed)
    return term()
  return Compose(*(build(term) for term in REWARDS[name]))
