"""Write the actor of a training checkpoint alone, as a small policy file.

    python recipes/export_policy.py runs/ppo_sync_s0/best.pt policies/sync.pt

The policy file holds the actor's weights (with its observation statistics),
the training config and the frame and iteration counters, and where it came
from; `agile_rl.load_policy` and recipes/evaluate.py read it like a checkpoint.
"""

import argparse
import os

from agile_rl.objectives.policy import export_policy


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("checkpoint", help="a training checkpoint (runs/<run>/*.pt)")
  parser.add_argument("policy", help="the policy file to write, e.g. policies/sync.pt")
  parser.add_argument("--note", default="", help="free text stored with it")
  args = parser.parse_args(argv)
  policy = export_policy(args.checkpoint, args.policy, note=args.note)
  print(f"wrote {args.policy} ({os.path.getsize(args.policy) / 1e6:.2f} MB): "
        f"{policy['config']['reward']} reward, {policy['frames']:,} frames")


if __name__ == "__main__":
  main()
