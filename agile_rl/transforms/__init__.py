"""TorchRL transforms over the raw keys of agile_rl.envs.

Planned (issue 3, not yet here): the CTBR low-level controller (an action
transform from [-1, 1]^4 to rotor thrusts in N), the 19-number "observation",
the target / gate-bonus / synchronisation reward terms and episode bookkeeping.
"""
