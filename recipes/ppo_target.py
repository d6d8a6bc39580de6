"""PPO with the thesis's target reward (SPEC section 6, thesis section 3.3).

    python recipes/ppo_target.py [--help]
"""

from ppo import main

if __name__ == "__main__":
  main("ppo_target", reward="target")
