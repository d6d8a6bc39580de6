"""PPO with the sync reward and what goes beyond the thesis to make traversal learn.

    python recipes/ppo_sync_plus.py [--help]

The same loop, reward and evaluation as recipes/ppo_sync.py (the faithful
recipe), plus a curriculum over the gate's start angle (`--curriculum
gate_angle`, agile_rl/objectives/curriculum.py): training starts with the
gate released within ±0.1 rad, nearly still, and widens the range by 0.15 rad
each time 70 % of the training episodes (stochastic actions) succeed, up to
the full ±π/2. The periodic evaluation always uses the full ranges.
docs/learning.md compares it with the faithful recipe.
"""

from ppo import main

if __name__ == "__main__":
  main("ppo_sync_plus", reward="sync", curriculum="gate_angle")
