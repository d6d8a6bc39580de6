"""PPO with the thesis's sparse reward (SPEC section 6, thesis section 3.3).

    python recipes/ppo_sparse.py [--help]
"""

from ppo import main

if __name__ == "__main__":
  main("ppo_sparse", reward="sparse")
