"""The swinging-gate task and the TorchRL envs over it."""

from agile_rl.envs.batched_env import BatchedGateEnv
from agile_rl.envs.composer_env import ComposerGateEnv
from agile_rl.envs.factory import make_base_env
from agile_rl.envs.initial_state import RANGES, StartRanges, TARGET_POSITION
from agile_rl.envs.task import SwingingGateTask, make_composer_env
# Last: the full stack imports agile_rl.transforms, which reads agile_rl.envs.
from agile_rl.envs.make_env import find_transforms, make_env

__all__ = [
    "BatchedGateEnv", "ComposerGateEnv", "RANGES", "StartRanges",
    "SwingingGateTask", "TARGET_POSITION", "find_transforms", "make_base_env",
    "make_composer_env", "make_env",
]
