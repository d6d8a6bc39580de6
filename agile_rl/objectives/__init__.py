"""PPO for agile_rl, from torchrl's ClipPPOLoss and GAE.

Planned (issue 4, not yet here): actor and critic networks, the PPO
configuration and policy loading.
"""
