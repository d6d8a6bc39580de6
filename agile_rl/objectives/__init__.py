"""PPO for agile_rl, from torchrl's ClipPPOLoss and GAE: networks, configuration,
checkpoints and policy loading. The training loop is recipes/ppo.py."""

from agile_rl.objectives.checkpoint import load_checkpoint, save_checkpoint
from agile_rl.objectives.config import PPOConfig
from agile_rl.objectives.networks import RunningNorm, make_actor_critic
from agile_rl.objectives.policy import (DeterministicPolicy, controller_options,
                                        load_policy)

__all__ = ["DeterministicPolicy", "PPOConfig", "RunningNorm", "controller_options",
           "load_checkpoint", "load_policy", "make_actor_critic", "save_checkpoint"]
