"""Outcome rates of a set of episodes with Wilson 95 % intervals."""

import math

import numpy as np

from agile_rl.envs.termination import CRASH_CAUSES
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS
from agile_rl.transforms.rewards import GATE_RADIUS, PASSAGE_OPENING

Z_95 = 1.959963984540054
"""Standard normal quantile of a two-sided 95 % interval."""


def wilson_interval(count, total, z=Z_95):
  """Wilson score interval (low, high) of a binomial proportion count/total.

  Unlike the normal approximation it stays inside [0, 1] and is not empty
  at 0 or `total` successes, where our rates often are.
  """
  if total <= 0:
    raise ValueError(f"total={total}; allowed values: integers >= 1")
  if not 0 <= count <= total:
    raise ValueError(f"count={count}; allowed values: 0..total ({total})")
  p = count / total
  denominator = 1 + z * z / total
  centre = (p + z * z / (2 * total)) / denominator
  half = z / denominator * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total))
  return max(0.0, centre - half), min(1.0, centre + half)


def rate(mask):
  """{"count", "total", "rate", "ci95"} of a boolean array."""
  mask = np.asarray(mask, dtype=bool)
  count, total = int(mask.sum()), int(mask.size)
  return {"count": count, "total": total, "rate": count / total,
          "ci95": list(wilson_interval(count, total))}


def summarize(episodes):
  """The thesis's table (success, crashed, not passed) and more, from
  `run_episodes(...)["episodes"]`."""
  outcome = np.asarray(episodes["outcome"])
  success = outcome == SUCCESS
  summary = {
      "episodes": int(outcome.size),
      "success": rate(success),
      "crashed": rate(outcome == CRASHED),
      "not_passed": rate(outcome == NOT_PASSED),
      "strict_success": rate(episodes["strict_success"]),
      "traversed_strict": rate(episodes["traversed_strict"]),
      "mean_return": float(np.mean(episodes["return"])),
      "mean_episode_length": float(np.mean(episodes["step_count"])),
      "median_final_distance": float(np.median(episodes["final_distance"])),
      "median_closest_gate_distance": float(
          np.median(episodes["closest_gate_distance"])),
  }
  if "crash_cause" in episodes:  # evaluations before it was recorded lack it
    causes = np.asarray(episodes["crash_cause"])
    summary["crash_causes"] = {name: int((causes == code).sum())
                               for code, name in CRASH_CAUSES.items() if code}
  if "traversal_mismatch" in episodes:
    # sideways velocity relative to the ring [m/s]: at traversals, at gate hits
    traversal = np.asarray(episodes["traversal_mismatch"])
    traversal = traversal[np.isfinite(traversal)]
    hits = np.asarray(episodes["final_mismatch"])[np.asarray(episodes["crash_cause"]) == 1]
    summary["median_traversal_mismatch"] = float(np.median(traversal)) if traversal.size else None
    summary["median_gate_contact_mismatch"] = float(np.median(hits)) if hits.size else None
  if "final_lead" in episodes:
    # which side of the moving ring hits the drone: behind it, the drone
    # was late for the opening (episodes.swing_lead)
    hit = np.asarray(episodes["crash_cause"]) == 1
    lead = np.asarray(episodes["final_lead"])[hit]
    summary["gate_contacts_behind_ring"] = int((lead < 0).sum())
    summary["gate_contacts_ahead_of_ring"] = int((lead > 0).sum())
    traversal = np.asarray(episodes["traversal_lead"])
    traversal = traversal[np.isfinite(traversal)]
    summary["median_traversal_lead"] = float(np.median(traversal)) if traversal.size else None
  if "crossing_miss" in episodes:
    # where the first crossing of the gate plane went: the bonus sphere,
    # the rest of the opening (passed, no bonus), or beside the ring
    miss = np.asarray(episodes["crossing_miss"], dtype=float)  # m
    crossed = miss[np.isfinite(miss)]
    summary["gate_plane_crossings"] = {
        "within_bonus_radius": int((crossed < GATE_RADIUS).sum()),
        "inside_ring": int(((crossed >= GATE_RADIUS) & (crossed < PASSAGE_OPENING)).sum()),
        "beside_ring": int((crossed >= PASSAGE_OPENING).sum()),
        "never": int(miss.size - crossed.size)}
    summary["median_crossing_miss"] = float(np.median(crossed)) if crossed.size else None
  steps = np.asarray(episodes["traversal_step"])[success]
  summary["median_traversal_step"] = float(np.median(steps)) if steps.size else None
  return summary
