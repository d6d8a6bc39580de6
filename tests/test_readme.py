"""The README's custom-reward example runs as written."""

import pathlib
import re


def test_custom_reward_example_runs(capsys):
  readme = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
  blocks = re.findall(r"```python\n(# example: custom reward.*?)```", readme,
                      re.S)
  assert len(blocks) == 1
  namespace = {}
  exec(compile(blocks[0], "README.md", "exec"), namespace)
  rollout = namespace["rollout"]
  speed = rollout["next", "reward_terms", "speed"]
  assert speed.shape == (64, 10, 1) and (speed <= 0).all() and (speed < 0).any()
  total = sum(rollout["next", "reward_terms", k]
              for k in ("target", "gate", "sync", "speed"))
  assert (rollout["next", "reward"] - total).abs().max() < 1e-5
  namespace["env"].close()
