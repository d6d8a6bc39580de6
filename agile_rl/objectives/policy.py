"""`load_policy`: a trained actor as a deterministic ``"observation"`` -> ``"action"`` module.

`export_policy` writes the actor of a training checkpoint alone (a policy
file, a tenth of the checkpoint's size: no critic, no optimiser state), as
committed under ``policies/``; `average_policies` writes the mean of several;
`load_policy` reads either kind.
"""

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from agile_rl.objectives.averaging import WeightAverage
from agile_rl.objectives.checkpoint import (FORMAT, load_checkpoint, read_state,
                                            save_checkpoint)
from agile_rl.objectives.config import PPOConfig, with_current_names
from agile_rl.objectives.networks import make_actor_critic
from agile_rl.transforms.ctbr import SPEC_CONTROLLER


class DeterministicPolicy(TensorDictModuleBase):
  """Runs an actor with its mean action (no sampling), without gradients."""

  def __init__(self, actor, controller_options=None):
    super().__init__()
    self.actor = actor
    self.in_keys = ["observation"]
    self.out_keys = ["action"]
    # the controller it was trained with (`controller_options`), which
    # `run_episodes` uses unless told otherwise; {}: unknown
    self.controller_options = dict(controller_options or {})

  def forward(self, tensordict):
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
      return self.actor(tensordict)


def config_from_dict(values):
  """The `PPOConfig` of a checkpoint's config dict (tuples restored)."""
  fields = {name: tuple(value) if isinstance(value, list) else value
            for name, value in values.items()}
  return PPOConfig(**fields)


def build_actor(config):
  actor, _, _ = make_actor_critic(config.actor_hidden, config.critic_hidden,
                                  distribution=config.distribution,
                                  initial_log_std=config.initial_log_std,
                                  mirror_symmetric=config.mirror_symmetric,
                                  hidden_dtype=config.hidden_dtype,
                                  action_std_min=config.action_std_min)
  return actor


def build_actor_critic(config):
  """(actor, critic, observation norm) of a `PPOConfig`, as training builds
  them (`make_actor_critic` with every network option of the config)."""
  return make_actor_critic(
      config.actor_hidden, config.critic_hidden,
      distribution=config.distribution, initial_log_std=config.initial_log_std,
      privileged_critic=config.privileged_critic,
      observation_scales=config.observation_scales,
      normalize_value=config.normalize_value,
      mirror_symmetric=config.mirror_symmetric, hidden_dtype=config.hidden_dtype,
      action_std_min=config.action_std_min)


POLICY_FORMAT = "agile_rl.policy/1"
POLICY_KEYS = ("config", "actor", "frames", "iteration")


def export_policy(checkpoint_path, policy_path, **provenance):
  """Writes the actor, config and counters of a training checkpoint to a
  policy file (atomically); `provenance` (e.g. command, wall time) is stored
  beside them. Returns the policy file's state."""
  return write_policy(policy_path, load_checkpoint(checkpoint_path),
                      source=str(checkpoint_path), provenance=dict(provenance))


def write_policy(policy_path, state, **fields):
  """Writes the POLICY_KEYS of `state` ("config": a PPOConfig dict, "actor":
  its state dict, "frames", "iteration"), updated by `fields`, as a policy
  file (atomically); returns what it wrote."""
  policy = {key: state[key] for key in POLICY_KEYS}
  policy.update(fields)
  save_checkpoint(policy_path, dict(policy, format=POLICY_FORMAT))
  return policy


# The fields that make two policies' actors the same function of the same
# observation, and fly them with the same controller.
AVERAGE_MATCHING_FIELDS = ("actor_hidden", "distribution", "mirror_symmetric",
                           "hidden_dtype", "normalize_observations",
                           "observation_scales", "rate_loop", "rate_d_gains",
                           "yaw_rate_max", "hide_gate_after_passage")


def average_policies(paths, policy_path, **provenance):
  """Writes a policy file whose actor is the mean of the actors of `paths`
  (policy files or checkpoints of one run's late iterations, e.g. those
  `keep_checkpoints` writes); config and counters are the last path's. Float
  tensors (weights, log std, observation statistics) are averaged, as
  `WeightAverage` does during training; integer ones are the last path's.
  Returns its state.

  Raises:
    ValueError: fewer than two paths, or policies whose networks or
      controllers differ (the message names both files and the field).
  """
  paths = [str(path) for path in paths]
  if len(paths) < 2:
    raise ValueError(f"paths: {len(paths)} given; averaging needs at least two "
                     "policy files or checkpoints")
  states = [read_policy(path) for path in paths]
  last = states[-1]
  for path, state in zip(paths, states):
    for field in AVERAGE_MATCHING_FIELDS:
      mine, theirs = state["config"].get(field), last["config"].get(field)
      if mine != theirs:
        raise ValueError(f"{path!r} has {field}={mine!r} but {paths[-1]!r} has "
                         f"{theirs!r}; only policies of one architecture and "
                         "controller can be averaged")
    if set(state["actor"]) != set(last["actor"]):
      raise ValueError(f"{path!r} and {paths[-1]!r} have different actor parameters")
  average = WeightAverage()
  for state in states:
    average.update(state["actor"])
  return write_policy(policy_path, last, actor=average.averaged_state_dict(), source=paths,
                      provenance=dict(provenance,
                                      averaged_frames=[s["frames"] for s in states]))


def read_policy(path):
  """The state of a policy file, or of a training checkpoint, with clear
  errors naming the file (missing, truncated, corrupt, foreign)."""
  state = read_state(path)
  if isinstance(state, dict) and state.get("format") == POLICY_FORMAT:
    missing = [key for key in POLICY_KEYS if key not in state]
    if missing:
      raise ValueError(f"policy file {str(path)!r} lacks {', '.join(missing)}")
    state["config"] = with_current_names(state["config"])
    return state
  if isinstance(state, dict) and state.get("format") == FORMAT:
    return load_checkpoint(path)
  found = state.get("format") if isinstance(state, dict) else type(state).__name__
  raise ValueError(f"{str(path)!r} is neither an agile_rl policy file nor a "
                   f"checkpoint (format {found!r}; expected {POLICY_FORMAT!r} "
                   f"or {FORMAT!r})")


def controller_options(path):
  """The `make_env` / `run_episodes` keyword arguments of the controller a
  policy file or checkpoint was trained with: ``{"rate_loop": ...,
  "rate_d_gains": (roll, pitch, yaw), "yaw_rate_max": rad/s}`` (files from
  before an option: SPEC's, "control", (1, 1, 1) and 3), and
  ``"hide_gate_after_passage": True`` if its observation was trained so. A
  policy flies as trained only with them: ``make_env(n, **controller_options(path))``."""
  config = read_policy(path)["config"]
  options = {name: config.get(name, spec) for name, spec in SPEC_CONTROLLER.items()}
  options = dict(options, rate_d_gains=tuple(options["rate_d_gains"]),
                 yaw_rate_max=float(options["yaw_rate_max"]))
  if config.get("hide_gate_after_passage"):
    options["hide_gate_after_passage"] = True
  return options


def load_policy(path):
  """The deterministic policy of a policy file (``policies/*.pt``) or a
  training checkpoint: reads ``"observation"`` (19 float32) and writes
  ``"action"`` in [-1, 1]^4, for `make_env(..., **controller_options(path))`
  of any ``num_envs`` (the controller it was trained with). The file is read
  as data (weights_only). Its ``controller_options`` attribute holds them,
  and `run_episodes` flies it with them unless given others."""
  state = read_policy(path)
  actor = build_actor(config_from_dict(state["config"]))
  actor.load_state_dict(state["actor"])
  actor.eval()
  return DeterministicPolicy(actor, controller_options(path))
