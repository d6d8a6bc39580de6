"""TorchRL transforms over the raw keys of agile_rl.envs.

- `CTBRController`: the policy's action in [-1, 1]^4 (collective thrust, body
  rates) to the base env's four rotor thrusts [N].
- `GateObservation`: the policy's 19-number "observation".
"""

from agile_rl.transforms.ctbr import CTBRController
from agile_rl.transforms.observation import (OBSERVATION_LAYOUT,
                                             OBSERVATION_SIZE, GateObservation)

__all__ = ["CTBRController", "GateObservation", "OBSERVATION_LAYOUT",
           "OBSERVATION_SIZE"]
