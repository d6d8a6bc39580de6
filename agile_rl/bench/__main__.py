"""Command line of the benchmark suite: ``python -m agile_rl.bench NAME [options]``."""

import argparse
import json
import sys

from agile_rl.bench import collect_bench, env_bench, train_bench, update_bench

BENCHMARKS = {"env": env_bench, "collect": collect_bench, "update": update_bench,
              "train": train_bench}


def main(argv=None):
  parser = argparse.ArgumentParser(
      prog="python -m agile_rl.bench",
      description="agile_rl benchmarks; each prints one JSON object and "
                  "measures its baseline in the same run.")
  sub = parser.add_subparsers(dest="name", required=True)
  for name, module in BENCHMARKS.items():
    module.add_arguments(sub.add_parser(name, help=module.__doc__.splitlines()[0]))
  args = parser.parse_args(argv)
  result = BENCHMARKS[args.name].run(args)
  json.dump(result, sys.stdout, indent=2)
  print()


if __name__ == "__main__":
  main()
