"""`run_episodes`: a policy's deterministic episodes on a batch, one record each.

The thesis's protocol (SPEC section 8): every episode draws its gate angle and
drone start, the policy acts with its mean action, and each episode ends in
success, crashed or not passed. A batch of simulations runs the episodes
side by side; a simulation that finishes an episode starts its next one at
once, until every simulation has run its share.
"""

import functools

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from agile_rl.envs import make_env
from agile_rl.envs.initial_state import TARGET_POSITION, start_ranges
from agile_rl.envs.termination import MAX_EPISODE_STEPS, crash_cause
from agile_rl.transforms.ctbr import SPEC_CONTROLLER
from agile_rl.transforms.episode import CRASHED
from agile_rl.transforms.rewards import GATE_BONUS, gate_plane_crossing, make_reward

EPISODE_FIELDS = {
    # name: (unit, meaning)
    "simulation": ("index", "the simulation of the batch that ran the episode"),
    "episode_index": ("count", "episodes that simulation ran before this one"),
    "start_drone_position": ("m, world frame", "drone position at the reset"),
    "start_gate_angle": ("rad", "gate hinge angle at the reset (released from rest)"),
    "outcome": ("1 success, 2 crashed, 3 not passed", "how the episode ended"),
    "step_count": ("control steps", "length of the episode (700 = full)"),
    "return": ("reward units", "undiscounted sum of the reward"),
    "traversed": ("bool", "came within 0.1 m of the ring centre (thesis)"),
    "traversal_step": ("control step", "first step within 0.1 m, -1 never"),
    "traversed_strict": ("bool", "crossed the gate plane in +x inside the ring"),
    "strict_success": ("bool", "strict traversal, 700 steps, within 0.5 m of the target"),
    "final_distance": ("m", "drone to target at the episode's last step"),
    "closest_gate_distance": ("m", "smallest drone to ring-centre distance"),
    "crash_cause": ("0 none, 1 gate contact, 2 flipped, 3 ground, 4 lost",
                    "why a crashed episode ended (termination.CRASH_CAUSES)"),
    "traversal_mismatch": ("m/s", "|(v_gate - v_drone)_yz| at the traversal step "
                           "(sideways velocity relative to the ring), NaN never"),
    "final_mismatch": ("m/s", "the same at the episode's last step (a crash's instant)"),
    "traversal_lead": ("m", "(p_drone - p_ring)_yz along the ring's sideways motion at "
                       "the traversal step: > 0 ahead of the moving ring, < 0 behind "
                       "it (its trailing side), 0 still ring, NaN never"),
    "final_lead": ("m", "the same at the episode's last step (a crash's instant)"),
    "crossing_miss": ("m", "in-plane distance from the ring centre where the drone "
                      "first crossed the gate plane in +x (< 0.1 the bonus "
                      "sphere's radius, < 0.205 inside the ring), NaN never"),
}

TRAJECTORY_FIELDS = {
    "drone_position": "m, world frame",
    "drone_linear_velocity": "m/s, world frame",
    "gate_position": "m, world frame, ring centre",
    "qpos": "the simulation's joint positions (drone free joint, hinge), for rendering",
}


def _own_random_stream(run):
  """Runs `run` on a fork of torch's global random stream. An evaluation seeds
  that stream (the same draws every time) and must leave the caller's alone: a
  training run that evaluates then draws the same exploration noise and
  minibatches as one that does not. (Until session 57 each evaluation reseeded
  it, so a run's noise and minibatches repeated every eval_every iterations.)"""
  @functools.wraps(run)
  def forked(*args, **kwargs):
    with torch.random.fork_rng(devices=[]):
      return run(*args, **kwargs)
  return forked


@_own_random_stream
def run_episodes(policy, episodes, ranges="train", seed=0, reward="sync",
                 num_envs=1024, trajectories=0, rate_loop=None,
                 gate_bonus=GATE_BONUS, rate_d_gains=None,
                 yaw_rate_max=None, hide_gate_after_passage=None):
  """Runs `episodes` deterministic episodes of `policy` and records each.

  Args:
    policy: a module reading ``"observation"`` (or raw keys) and writing
      ``"action"`` in [-1, 1]^4, e.g. `agile_rl.load_policy(path)`; or
      ``"random"`` for uniform random actions.
    episodes: number of episodes (>= 1).
    ranges: start ranges, "train", "test" or a `StartRanges`.
    seed: seeds the start states (and the random policy's actions).
    reward: the reward function whose return is recorded.
    num_envs: simulations stepped side by side (at most `episodes`).
    trajectories: record the whole path of this many episodes (the first
      episode of the first simulations), for figures and videos.
    rate_loop, rate_d_gains, yaw_rate_max: the CTBR rate loop, its D gains
      [-] and its yaw-rate setpoint at |a3| = 1 [rad/s], as in `make_env`:
      those the policy was trained with. None: the policy's own
      (`load_policy` records them as its ``controller_options``), else
      SPEC's ("control", the rl-games D gains, 3 rad/s).
    gate_bonus: the gate bonus in the recorded return, as in `make_env`.
    hide_gate_after_passage: the observation shows a still ring after the
      passage (`make_env`); None: as the policy was trained (its
      ``controller_options``), else off.

  Returns:
    ``{"episodes": {field: numpy array over episodes}, "trajectories":
    {field: (trajectories, 700, ...) numpy array, NaN after an episode's
    end}}``; fields and units in EPISODE_FIELDS and TRAJECTORY_FIELDS.
  """
  _check_arguments(policy, episodes, ranges, reward, num_envs, trajectories,
                   gate_bonus)
  # a policy flies as trained only with its controller (without it, run
  # 25's 78 % policy scored 16 %): given options, else the policy's, else SPEC's
  given = {"rate_loop": rate_loop, "rate_d_gains": rate_d_gains,
           "yaw_rate_max": yaw_rate_max,
           "hide_gate_after_passage": hide_gate_after_passage}
  controller = {**SPEC_CONTROLLER, **getattr(policy, "controller_options", {}),
                **{name: value for name, value in given.items() if value is not None}}
  num_envs = min(num_envs, episodes)
  trajectories = min(trajectories, num_envs)
  # Simulation i runs quota[i] episodes; together exactly `episodes`.
  quota = np.full(num_envs, episodes // num_envs)
  quota[:episodes % num_envs] += 1

  torch.manual_seed(seed)
  env = make_env(num_envs, reward=reward, ranges=ranges, seed=seed,
                 training=False, gate_bonus=gate_bonus, **controller)
  if isinstance(policy, str):
    policy = RandomPolicy(env.action_spec)
  target = torch.as_tensor(TARGET_POSITION, dtype=torch.float32)
  records = {name: [] for name in EPISODE_FIELDS}
  paths = {name: [] for name in TRAJECTORY_FIELDS}
  finished = np.zeros(num_envs, dtype=int)
  try:
    td = env.reset()
    start_position = td["drone", "position"].float().clone()
    start_angle = td["gate", "angle"].float().squeeze(-1).clone()
    closest = torch.full((num_envs,), float("inf"))
    at_traversal = torch.full((num_envs,), float("nan"))
    lead_at_traversal = torch.full((num_envs,), float("nan"))
    crossing_miss = torch.full((num_envs,), float("nan"))
    step = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
      while (finished < quota).any():
        td = policy(td)
        td, td_next = env.step_and_maybe_reset(td)
        transition = td["next"]
        drone = transition["drone", "position"].float()
        gate = transition["gate", "position"].float()
        closest = torch.minimum(closest, torch.linalg.vector_norm(drone - gate, dim=-1))
        mismatch = torch.linalg.vector_norm(
            (transition["gate", "linear_velocity"]
             - transition["drone", "linear_velocity"]).float()[:, 1:], dim=-1)
        lead = swing_lead(drone, gate, transition["gate", "linear_velocity"].float())
        first = transition["episode", "traversed"].squeeze(-1) & at_traversal.isnan()
        at_traversal = torch.where(first, mismatch, at_traversal)
        lead_at_traversal = torch.where(first, lead, lead_at_traversal)
        crossing, miss = gate_plane_crossing(
            td["drone", "position"].float(), drone, td["gate", "position"].float(), gate)
        crossing = crossing.squeeze(-1) & crossing_miss.isnan()
        crossing_miss = torch.where(crossing, miss.squeeze(-1), crossing_miss)
        if step < MAX_EPISODE_STEPS and trajectories:
          _record_path(paths, env, transition, trajectories)
        step += 1

        done = transition["done"].squeeze(-1).numpy()
        counted = done & (finished < quota)
        if counted.any():
          ids = torch.from_numpy(np.flatnonzero(counted))
          episode = transition["episode"][ids]
          records["simulation"].append(ids)
          records["episode_index"].append(torch.from_numpy(finished[counted]))
          records["start_drone_position"].append(start_position[ids])
          records["start_gate_angle"].append(start_angle[ids])
          for name in ("outcome", "step_count", "return", "traversed",
                       "traversal_step", "traversed_strict", "strict_success"):
            records[name].append(episode[name].squeeze(-1))
          records["final_distance"].append(
              torch.linalg.vector_norm(target - drone[ids], dim=-1))
          records["closest_gate_distance"].append(closest[ids])
          records["traversal_mismatch"].append(at_traversal[ids])
          records["final_mismatch"].append(mismatch[ids])
          records["traversal_lead"].append(lead_at_traversal[ids])
          records["final_lead"].append(lead[ids])
          records["crossing_miss"].append(crossing_miss[ids])
          cause = crash_cause(drone[ids].numpy(),
                              transition["drone", "quaternion"][ids].float().numpy(),
                              gate[ids].numpy())
          crashed = episode["outcome"].squeeze(-1).numpy() == CRASHED
          records["crash_cause"].append(torch.from_numpy(np.where(crashed, cause, 0)))
        finished += done
        if done.any():
          # The reset root holds the next episode's start state.
          ids = torch.from_numpy(np.flatnonzero(done))
          start_position[ids] = td_next["drone", "position"][ids].float()
          start_angle[ids] = td_next["gate", "angle"][ids].float().squeeze(-1)
          closest[ids] = float("inf")
          at_traversal[ids] = float("nan")
          lead_at_traversal[ids] = float("nan")
          crossing_miss[ids] = float("nan")
        td = td_next
  finally:
    env.close()

  result = {"episodes": {name: torch.cat(values).numpy()
                         for name, values in records.items()}}
  result["trajectories"] = _stack_paths(paths, trajectories)
  return result


def swing_lead(drone_position, gate_position, gate_velocity, still=1e-3):
  """How far [m] the drone is ahead of the ring centre along the ring's
  sideways (y-z) motion: (p_drone - p_ring)_yz . v_ring / |v_ring|, world
  frame; < 0 on the ring's trailing side, 0 where the ring moves slower than
  `still` m/s. Positions (..., 3) m, velocity (..., 3) m/s; returns (...)."""
  offset = (drone_position - gate_position)[..., 1:]
  velocity = gate_velocity[..., 1:]
  speed = torch.linalg.vector_norm(velocity, dim=-1)
  along = (offset * velocity).sum(-1) / speed.clamp_min(still)
  return torch.where(speed > still, along, torch.zeros_like(along))


def _record_path(paths, env, transition, count):
  paths["drone_position"].append(transition["drone", "position"][:count].float())
  paths["drone_linear_velocity"].append(
      transition["drone", "linear_velocity"][:count].float())
  paths["gate_position"].append(transition["gate", "position"][:count].float())
  # The base env's state after this step (before any reset of the step's
  # done simulations, which the next step_and_maybe_reset would do).
  paths["qpos"].append(torch.from_numpy(np.array(env.base_env.qpos[:count],
                                                 dtype=np.float32)))
  alive = ~transition["done"][:count].squeeze(-1)
  paths.setdefault("_alive", []).append(alive)


def _stack_paths(paths, count):
  if not count:
    return {}
  alive = torch.stack(paths.pop("_alive"), dim=1)  # (count, steps)
  # A path ends at its first done: keep that step, blank what follows.
  ended = (~alive).cumsum(dim=1)
  keep = (ended == 0) | ((ended == 1) & ~alive)
  result = {}
  for name, values in paths.items():
    stacked = torch.stack(values, dim=1)  # (count, steps, size)
    # qpos is read after the done simulations were reset: not at the done step.
    stacked[~(alive & keep) if name == "qpos" else ~keep] = float("nan")
    # All episodes may end before 700 steps: pad to the full length.
    padded = torch.full((count, MAX_EPISODE_STEPS, stacked.shape[-1]), float("nan"))
    padded[:, :stacked.shape[1]] = stacked
    result[name] = padded.numpy()
  return result


def _check_arguments(policy, episodes, ranges, reward, num_envs, trajectories,
                     gate_bonus):
  if isinstance(policy, str) and policy != "random":
    raise ValueError(f"policy={policy!r}; allowed values: a policy module or 'random'")
  for name, value, low in (("episodes", episodes, 1), ("num_envs", num_envs, 1),
                           ("trajectories", trajectories, 0)):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
      raise ValueError(f"{name}={value!r}; allowed values: integers >= {low}")
  start_ranges(ranges)
  make_reward(reward, gate_bonus)
