"""Average the actors of several checkpoints of one run into one policy file.

    python recipes/ppo_sync_plus.py --keep-checkpoints true ...
    python recipes/average_policies.py policies/averaged.pt runs/<run>/checkpoints/*.pt

Late in a run the periodic evaluations swing by several points from one
checkpoint to the next (docs/learning.md, runs 16a and 17b); the mean of the
last checkpoints' weights is a policy near their centre. The result is a
policy file that `agile_rl.load_policy` and recipes/evaluate.py read.
"""

import argparse
import os

from agile_rl.objectives.policy import average_policies


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("policy", help="the policy file to write")
  parser.add_argument("checkpoints", nargs="+",
                      help="two or more checkpoints or policy files of one architecture")
  parser.add_argument("--note", default="", help="free text stored with it")
  args = parser.parse_args(argv)
  try:
    policy = average_policies(args.checkpoints, args.policy, note=args.note)
  except (ValueError, FileNotFoundError) as error:
    parser.error(str(error))
  frames = policy["provenance"]["averaged_frames"]
  print(f"wrote {args.policy} ({os.path.getsize(args.policy) / 1e6:.2f} MB): the mean "
        f"of {len(frames)} actors, {min(frames):,} to {max(frames):,} frames")


if __name__ == "__main__":
  main()
