"""`load_policy`: a trained actor as a deterministic ``"observation"`` -> ``"action"`` module."""

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from agile_rl.objectives.checkpoint import load_checkpoint
from agile_rl.objectives.config import PPOConfig
from agile_rl.objectives.networks import make_actor_critic


class DeterministicPolicy(TensorDictModuleBase):
  """Runs an actor with its mean action (no sampling), without gradients."""

  def __init__(self, actor):
    super().__init__()
    self.actor = actor
    self.in_keys = ["observation"]
    self.out_keys = ["action"]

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
                                  initial_log_std=config.initial_log_std)
  return actor


def load_policy(path):
  """The deterministic policy of a checkpoint: reads ``"observation"`` (19
  float32) and writes ``"action"`` in [-1, 1]^4, for `make_env(...)` of any
  ``num_envs``. The checkpoint is read as data (weights_only)."""
  state = load_checkpoint(path)
  actor = build_actor(config_from_dict(state["config"]))
  actor.load_state_dict(state["actor"])
  actor.eval()
  return DeterministicPolicy(actor)
