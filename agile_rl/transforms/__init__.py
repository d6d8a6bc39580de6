"""TorchRL transforms over the raw keys of agile_rl.envs.

Here: `GateObservation`, the policy's 19-number "observation".
Planned (issue 3, not yet here): the CTBR low-level controller (an action
transform from [-1, 1]^4 to rotor thrusts in N), the target / gate-bonus /
synchronisation reward terms and episode bookkeeping.
"""

from agile_rl.transforms.observation import (OBSERVATION_LAYOUT,
                                             OBSERVATION_SIZE, GateObservation)

__all__ = ["GateObservation", "OBSERVATION_LAYOUT", "OBSERVATION_SIZE"]
