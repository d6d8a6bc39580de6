"""TorchRL transforms over the raw keys of agile_rl.envs, each usable alone.

- `CTBRController`: the policy's action in [-1, 1]^4 (collective thrust, body
  rates) to the base env's four rotor thrusts [N].
- `GateObservation`: the policy's 19-number "observation".
- `TargetReward`, `GateBonus`, `SyncReward` and `make_reward(name)`: the
  thesis's reward terms and its three reward functions; `GateProgress`, a
  dense approach term beyond the thesis ("sync_progress"); `GatePassage`, a
  graded one for a safe passage ("sync_passage"); `GateVelocityMatch`, a
  potential for matching the ring's sideways velocity ("sync_velocity").
- `HideGateAfterPassage`: the "observation" of a still ring once the drone
  has passed through it (beyond the thesis).
- `EpisodeStats`: steps, return, traversal and each episode's outcome.
"""

from agile_rl.transforms.ctbr import CTBRController
from agile_rl.transforms.episode import OUTCOMES, EpisodeStats
from agile_rl.transforms.observation import (OBSERVATION_LAYOUT,
                                             OBSERVATION_SIZE, GateObservation,
                                             HideGateAfterPassage)
from agile_rl.transforms.rewards import (REWARDS, GateBonus, GatePassage,
                                         GateProgress, GateVelocityMatch,
                                         RewardTerm, SyncReward, TargetReward,
                                         make_reward)

__all__ = [
    "CTBRController", "EpisodeStats", "GateBonus", "GateObservation", "GatePassage",
    "GateProgress", "GateVelocityMatch", "HideGateAfterPassage",
    "OBSERVATION_LAYOUT", "OBSERVATION_SIZE", "OUTCOMES", "REWARDS",
    "RewardTerm", "SyncReward", "TargetReward", "make_reward",
]
