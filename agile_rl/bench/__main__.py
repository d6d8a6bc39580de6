"""Command line of the benchmark suite: ``python -m agile_rl.bench NAME [options]``.

``python -m agile_rl.bench all`` runs the benchmarks that take minutes (every one
but ``train``, whose two training runs take hours), each with its defaults, and
prints one JSON object with a key per benchmark.
"""

import argparse
import json
import sys

from agile_rl.bench import (collect_bench, env_bench, scaling_bench, train_bench,
                            update_bench)

BENCHMARKS = {"env": env_bench, "scaling": scaling_bench, "collect": collect_bench,
              "update": update_bench, "train": train_bench}
QUICK = ("env", "scaling", "collect", "update")


def _defaults(name):
  parser = argparse.ArgumentParser()
  BENCHMARKS[name].add_arguments(parser)
  return parser.parse_args([])


def main(argv=None):
  parser = argparse.ArgumentParser(
      prog="python -m agile_rl.bench",
      description="agile_rl benchmarks; each prints one JSON object and "
                  "measures its baseline in the same run.")
  sub = parser.add_subparsers(dest="name", required=True)
  for name, module in BENCHMARKS.items():
    summary = module.__doc__.splitlines()[0].replace("%", "%%")  # argparse formats help
    module.add_arguments(sub.add_parser(name, help=summary))
  sub.add_parser("all", help=f"{', '.join(QUICK)} with their defaults, one after the other")
  args = parser.parse_args(argv)
  if args.name == "all":
    result = {"benchmark": "all"}
    for name in QUICK:
      print(f"running {name}", file=sys.stderr, flush=True)
      result[name] = BENCHMARKS[name].run(_defaults(name))
  else:
    result = BENCHMARKS[args.name].run(args)
  json.dump(result, sys.stdout, indent=2)
  print()


if __name__ == "__main__":
  main()
