"""PPO with the thesis's sync reward (SPEC section 6, thesis section 3.3).

    python recipes/ppo_sync.py [--help]
"""

from ppo import main

if __name__ == "__main__":
  main("ppo_sync", reward="sync")
