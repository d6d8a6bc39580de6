"""Episode bookkeeping: steps, return, traversal of the gate and each episode's outcome.

Keys, all under ``"episode"``, kept in the tensordict and cleared on (partial)
reset:
  step_count        control steps so far (the base env truncates at 700)
  return            sum of ``"reward"`` so far
  traversed         the thesis's criterion: the drone came within 0.1 m of the
                    ring centre at some control step
  traversal_step    the step of the first such approach, -1 before it
  traversed_strict  the drone's path crossed the gate plane (x = 2 m, flying
                    +x) inside the ring's opening, positions interpolated
                    linearly between control steps
  outcome           at the step an episode ends: SUCCESS (lasted 700 steps and
                    traversed), CRASHED (ended early), NOT_PASSED (lasted 700
                    steps, never traversed); RUNNING otherwise
  strict_success    at the end: strict traversal, 700 steps, and the drone
                    within 0.5 m of the target
  start_gate_angle  the gate's hinge angle at the episode's start, theta0
                    [rad, about world x, 0 = hanging], float32: which swing
                    an ended episode was judged on
"""

import torch
from torchrl.data import Bounded, Categorical, Unbounded
from torchrl.envs.transforms import Transform

from agile_rl.envs.initial_state import TARGET_POSITION
from agile_rl.envs.swinging_gate import RING_INNER_RADIUS
from agile_rl.transforms.episode_memory import carry_over
from agile_rl.transforms.rewards import (  # noqa: F401 (GATE_PLANE_X: here before)
    GATE_PLANE_X, GATE_RADIUS, gate_plane_crossing, within_gate)

RUNNING, SUCCESS, CRASHED, NOT_PASSED = 0, 1, 2, 3
OUTCOMES = {SUCCESS: "success", CRASHED: "crashed", NOT_PASSED: "not_passed"}
STRICT_TARGET_RADIUS = 0.5
"""Largest final distance to the target [m] of a strict success."""

_BOOL_KEYS = ("traversed", "traversed_strict", "strict_success")


def crosses_gate_inside(drone_before, drone_after, gate_before, gate_after,
                        opening=RING_INNER_RADIUS):
  """Where the drone's straight path between two control steps crosses the
  gate plane in +x inside the ring's opening, (..., 1). Positions [m], world."""
  crossing, miss = gate_plane_crossing(drone_before, drone_after, gate_before,
                                       gate_after)
  return crossing & (miss <= opening)


class EpisodeStats(Transform):
  """Writes the ``"episode"`` keys of the module docstring. Put it after the
  reward terms, so that the return sums the whole reward."""

  def __init__(self, gate_radius=GATE_RADIUS, target_position=TARGET_POSITION):
    super().__init__(in_keys=[], out_keys=[])
    self.gate_radius = float(gate_radius)
    self.register_buffer("target_position",
                         torch.as_tensor(target_position, dtype=torch.float64))

  def _step(self, tensordict, next_tensordict):
    drone0 = tensordict.get(("drone", "position"))
    drone1 = next_tensordict.get(("drone", "position"))
    gate0 = tensordict.get(("gate", "position"))
    gate1 = next_tensordict.get(("gate", "position"))
    step = tensordict.get(("episode", "step_count")) + 1
    reward = next_tensordict.get("reward")
    episode_return = tensordict.get(("episode", "return")) + reward.to(torch.float32)

    was_traversed = tensordict.get(("episode", "traversed"))
    near = within_gate(drone1, gate1, self.gate_radius)
    traversed = was_traversed | near
    traversal_step = torch.where(near & ~was_traversed, step,
                                 tensordict.get(("episode", "traversal_step")))
    strict = tensordict.get(("episode", "traversed_strict")) | crosses_gate_inside(
        drone0, drone1, gate0, gate1)

    terminated = next_tensordict.get("terminated")
    truncated = next_tensordict.get("truncated") & ~terminated
    outcome = torch.full_like(step, RUNNING)
    outcome = torch.where(terminated, CRASHED, outcome)
    outcome = torch.where(truncated & traversed, SUCCESS, outcome)
    outcome = torch.where(truncated & ~traversed, NOT_PASSED, outcome)
    target = self.target_position.to(drone1.dtype)
    near_target = torch.linalg.vector_norm(
        target - drone1, dim=-1, keepdim=True) <= STRICT_TARGET_RADIUS

    next_tensordict.set(("episode", "step_count"), step)
    next_tensordict.set(("episode", "return"), episode_return)
    next_tensordict.set(("episode", "traversed"), traversed)
    next_tensordict.set(("episode", "traversal_step"), traversal_step)
    next_tensordict.set(("episode", "traversed_strict"), strict)
    next_tensordict.set(("episode", "outcome"), outcome)
    next_tensordict.set(("episode", "strict_success"),
                        truncated & strict & near_target)
    next_tensordict.set(("episode", "start_gate_angle"),
                        tensordict.get(("episode", "start_gate_angle")))
    return next_tensordict

  def _reset(self, tensordict, tensordict_reset):
    shape = (*tensordict_reset.batch_size, 1)
    device = tensordict_reset.device
    zeros = lambda dtype: torch.zeros(shape, dtype=dtype, device=device)
    fresh = {"step_count": zeros(torch.int64), "return": zeros(torch.float32),
             "traversal_step": zeros(torch.int64) - 1,
             "outcome": zeros(torch.int64) + RUNNING}
    fresh.update({key: zeros(torch.bool) for key in _BOOL_KEYS})
    fresh["start_gate_angle"] = tensordict_reset.get(("gate", "angle")).to(torch.float32)
    for key, value in fresh.items():
      carry_over(tensordict, tensordict_reset, ("episode", key), value)
    return tensordict_reset

  def transform_observation_spec(self, observation_spec):
    shape = (*observation_spec.shape, 1)
    device = observation_spec.device
    specs = {
        "step_count": Unbounded(shape=shape, dtype=torch.int64, device=device),
        "return": Unbounded(shape=shape, dtype=torch.float32, device=device),
        "traversal_step": Unbounded(shape=shape, dtype=torch.int64,
                                    device=device),
        "outcome": Bounded(low=RUNNING, high=NOT_PASSED, shape=shape,
                           dtype=torch.int64, device=device),
        "start_gate_angle": Unbounded(shape=shape, dtype=torch.float32,
                                      device=device),
    }
    specs.update({key: Categorical(2, shape=shape, dtype=torch.bool,
                                   device=device) for key in _BOOL_KEYS})
    for key, spec in specs.items():
      observation_spec[("episode", key)] = spec
    return observation_spec


def first_episodes(rollout):
  """Reduces a rollout (batch..., time) to each simulation's first episode.

  Returns a dict of 1-D tensors over the simulations whose first episode
  ended within the rollout: ``outcome``, ``return``, ``step_count``, and the
  summary rates ``success_rate``, ``crashed_rate``, ``not_passed_rate``.
  """
  done = rollout["next", "done"].squeeze(-1)
  first = done & (done.cumsum(-1) == 1)  # the step each first episode ends
  episode = rollout["next", "episode"]
  result = {key: episode[key].squeeze(-1)[first]
            for key in ("outcome", "return", "step_count")}
  for code, name in OUTCOMES.items():
    result[f"{name}_rate"] = (result["outcome"] == code).float().mean().item()
  return result
