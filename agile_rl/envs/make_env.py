"""`make_env`: the base env with the whole transform stack, the policy-facing env."""

from torchrl.envs import Compose, TransformedEnv

from agile_rl.envs.factory import make_base_env
from agile_rl.transforms.ctbr import D_GAINS, OMEGA_MAX, CTBRController
from agile_rl.transforms.episode import EpisodeStats
from agile_rl.transforms.observation import GateObservation, HideGateAfterPassage
from agile_rl.transforms.rewards import GATE_BONUS, PASSAGE_OPENING, OneTimeTerm, make_reward


def make_env(num_envs, num_workers=1, reward="sync", ranges="train", seed=None,
             training=True, controller=None, rate_loop="control",
             rate_d_gains=D_GAINS, yaw_rate_max=OMEGA_MAX[2],
             gate_bonus=GATE_BONUS, passage_opening=PASSAGE_OPENING,
             passage_full_speed=0.0, sync_before_passage=1.0,
             hide_gate_after_passage=False, passage_max_speed=0.0, **base_kwargs):
  """The swinging-gate task as the policy sees it.

  Args:
    num_envs, num_workers, ranges, seed, training, **base_kwargs: as
      `make_base_env`.
    reward: the thesis's reward function, "target", "sparse" or "sync"
      (or "sync_progress", "sync_passage", "sync_velocity", "sync_through",
      "sync_through_hover", "sync_through_held", beyond the thesis; see
      `make_reward`).
    gate_bonus: the one-time gate bonus (the thesis's 100).
    passage_opening: miss distance [m] at which `GatePassage` pays nothing
      (rewards with that term only; see `make_reward`).
    passage_full_speed: crossing speed [m/s, world x] from which
      `GatePassage` pays in full, slower passages in proportion (0: any
      speed; rewards with that term only).
    passage_max_speed: crossing speed [m/s, world x] above which
      `GatePassage` pays less, nothing from twice it on (0: no limit;
      rewards with that term only).
    sync_before_passage: factor [-] on r_sync before the passage, in [0, 1]
      (reward "sync_through_held" only; 1: unscaled).
    controller: a `CTBRController` (None: the default one, with `rate_loop`).
    rate_loop: "control" (the rate law once per control step, 60 Hz) or
      "physics" (at every physics substep, inside the base env).
    rate_d_gains: D [-] of eq. 3.1 (roll, pitch, yaw) of the default
      controller: SPEC's (1, 1, 1) gives the rate loop time constants of
      (1 + D) / P, 0.08 s for roll and pitch; (0, 0, 0) halves them.
    yaw_rate_max: yaw-rate setpoint [rad/s, body frame] at |a3| = 1 of the
      default controller (SPEC's choice: 3); 0 holds the heading: the rate
      loop keeps the yaw rate at zero whatever the policy's a3.
    hide_gate_after_passage: after the passage through the ring, the
      observation shows the ring hanging still (`HideGateAfterPassage`;
      beyond the thesis; rewards with a gate bonus or passage term only).

  Returns:
    ``TransformedEnv(make_base_env(...), Compose(CTBRController,
    GateObservation, <reward terms>, [HideGateAfterPassage,] EpisodeStats))``. Policy-facing keys:
    ``"observation"`` (19 float32, see GateObservation) and ``"action"`` in
    [-1, 1]^4 (collective thrust, roll, pitch, yaw rate; see CTBRController).
    The raw keys, ``("reward_terms", NAME)`` and ``"episode"`` stay available.
  """
  # bad names fail here, before any env is built
  rewards = make_reward(reward, gate_bonus, passage_opening, passage_full_speed,
                        sync_before_passage, passage_max_speed)
  after_rewards = []  # transforms that read the rewards' memories of the step's end
  if hide_gate_after_passage:
    passage_keys = [term.paid_key for term in rewards if isinstance(term, OneTimeTerm)]
    if not passage_keys:
      raise ValueError(f"hide_gate_after_passage=True needs a reward with a gate "
                       f"bonus or passage term; reward={reward!r} has none")
    after_rewards.append(HideGateAfterPassage(passage_keys))
  if not yaw_rate_max >= 0:
    raise ValueError(f"yaw_rate_max={yaw_rate_max!r}; allowed values: >= 0 rad/s "
                     "(0 holds the heading)")
  controller = controller or CTBRController(
      rate_loop=rate_loop, d_gains=rate_d_gains,
      omega_max=(*OMEGA_MAX[:2], yaw_rate_max))
  if controller.rate_loop == "physics":
    base_kwargs["rate_law"] = controller.law
  base = make_base_env(num_envs, num_workers, ranges=ranges, seed=seed,
                       training=training, **base_kwargs)
  return TransformedEnv(base, Compose(
      controller, GateObservation(), rewards, *after_rewards, EpisodeStats()))


def find_transforms(env, kind):
  """The transforms of `env`'s stack that are instances of `kind`, in order,
  nested `Compose`s searched (e.g. ``find_transforms(env, GatePassage)`` for
  a term of the reward's Compose, to change its parameters during training)."""
  found = []
  def search(transform):
    if isinstance(transform, Compose):
      for child in transform:
        search(child)
    elif isinstance(transform, kind):
      found.append(transform)
  search(env.transform)
  return found
