"""Evaluation under the thesis's protocol: episodes, outcome tables, figures, videos.

- `run_episodes`: a policy's deterministic episodes on a batch, one record each.
- `summarize`, `wilson_interval`: outcome rates with 95 % intervals.
- `write_evaluation`, `load_evaluation`, `markdown_table`: JSON and Markdown.
- `FlyToPoint`: a scripted position controller, for checks against known behaviour.
- `THESIS_RESULTS`: the numbers to compare with (SPEC section 8).
"""

from agile_rl.evaluation.episodes import EPISODE_FIELDS, TRAJECTORY_FIELDS, run_episodes
from agile_rl.evaluation.report import load_evaluation, markdown_table, write_evaluation
from agile_rl.evaluation.scripted import FlyToPoint
from agile_rl.evaluation.statistics import summarize, wilson_interval
from agile_rl.evaluation.thesis import THESIS_RESULTS

__all__ = ["EPISODE_FIELDS", "FlyToPoint", "THESIS_RESULTS", "TRAJECTORY_FIELDS",
           "load_evaluation", "markdown_table", "run_episodes", "summarize",
           "wilson_interval", "write_evaluation"]
