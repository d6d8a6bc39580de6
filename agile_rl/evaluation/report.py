"""An evaluation as files: ``evaluation.json.gz`` (summary, every episode, the
recorded paths), ``summary.json`` (the summary alone) and ``table.md`` (the
thesis's table with our counts, rates and intervals)."""

import gzip
import json
import os

import numpy as np

from agile_rl.evaluation.thesis import THESIS_RESULTS

_ROWS = (("success", "success"), ("crashed", "crashed"),
         ("not_passed", "not passed"), ("strict_success", "strict success"))


def markdown_table(summary, title="", thesis_policy=None, ranges=None):
  """Rows success / crashed / not passed / strict success: count, %, Wilson
  95 % interval, and the thesis's % when `thesis_policy` names one."""
  thesis = THESIS_RESULTS.get(thesis_policy, {}).get(ranges)
  lines = [f"**{title}** ({summary['episodes']} episodes)", ""] if title else []
  header = "| outcome | count | % | 95 % CI |"
  rule = "| --- | ---: | ---: | ---: |"
  if thesis:
    header += " thesis % |"
    rule += " ---: |"
  lines += [header, rule]
  for index, (key, label) in enumerate(_ROWS):
    row = summary[key]
    low, high = row["ci95"]
    line = (f"| {label} | {row['count']} | {100 * row['rate']:.2f} | "
            f"{100 * low:.2f}–{100 * high:.2f} |")
    if thesis:
      line += f" {thesis[index]:.2f} |" if index < 3 else " – |"
    lines.append(line)
  causes = summary.get("crash_causes")
  if causes and summary["crashed"]["count"]:
    lines += ["", "crashes: " + ", ".join(f"{name} {count}"
                                         for name, count in causes.items())]
  mismatch = [(label, summary.get(key)) for label, key in (
      ("traversals", "median_traversal_mismatch"),
      ("gate contacts", "median_gate_contact_mismatch"))]
  if any(value is not None for _, value in mismatch):
    lines += ["", "sideways velocity relative to the ring, median: " + ", ".join(
        f"at {label} {value:.2f} m/s" for label, value in mismatch if value is not None)]
  if summary.get("gate_contacts_behind_ring") is not None and causes \
      and causes.get("gate contact"):
    lines += ["", f"gate contacts on the ring's trailing side (drone behind the "
              f"moving ring) {summary['gate_contacts_behind_ring']}, leading side "
              f"{summary['gate_contacts_ahead_of_ring']}"]
  crossings = summary.get("gate_plane_crossings")
  if crossings:
    lines += ["", f"first crossing of the gate plane: within the bonus radius "
              f"(0.1 m) {crossings['within_bonus_radius']}, elsewhere inside the "
              f"ring {crossings['inside_ring']}, beside it {crossings['beside_ring']}, "
              f"never {crossings['never']}"]
  return "\n".join(lines) + "\n"


def write_evaluation(directory, result, summary, metadata):
  """Writes evaluation.json.gz (metadata, summary, episodes as columns,
  trajectories), summary.json and table.md into `directory`; returns the
  paths of the first and the last."""
  os.makedirs(directory, exist_ok=True)
  payload = {"metadata": metadata, "summary": summary,
             "episodes": {name: _plain(values)
                          for name, values in result["episodes"].items()},
             # qpos only serves renders, made at evaluation time: left out.
             "trajectories": {name: _plain(values)
                              for name, values in result["trajectories"].items()
                              if name != "qpos"}}
  json_path = os.path.join(directory, "evaluation.json.gz")
  _write_atomically(json_path, gzip.compress(
      json.dumps(payload, separators=(",", ":")).encode(), mtime=0))
  _write_atomically(os.path.join(directory, "summary.json"),
                    json.dumps({"metadata": metadata, "summary": summary}, indent=1))
  title = f"{metadata.get('policy', 'policy')}, {metadata.get('ranges')} ranges"
  table = markdown_table(summary, title, metadata.get("thesis_policy"),
                         metadata.get("ranges"))
  table_path = os.path.join(directory, "table.md")
  _write_atomically(table_path, table)
  return json_path, table_path


def load_evaluation(path):
  """An evaluation.json.gz (or a plain .json) as written by
  `write_evaluation`, arrays as numpy."""
  opener = gzip.open if str(path).endswith(".gz") else open
  with opener(path, "rt") as file:
    payload = json.load(file)
  for group in ("episodes", "trajectories"):
    payload[group] = {name: np.array(values, dtype=float if group == "trajectories"
                                     else None)
                      for name, values in payload[group].items()}
  for name, values in payload["episodes"].items():
    if values.dtype == object:  # a float field with NaN, written as null
      payload["episodes"][name] = np.array(
          [np.nan if value is None else value for value in values], dtype=float)
  for name in ("traversed", "traversed_strict", "strict_success"):
    if name in payload["episodes"]:
      payload["episodes"][name] = payload["episodes"][name].astype(bool)
  return payload


def _plain(values):
  """Numbers rounded to 3 decimals (mm, mrad), booleans as 0/1, NaN as null:
  a 5000-episode file stays a few hundred KB."""
  array = np.asarray(values)
  if array.dtype == bool or np.issubdtype(array.dtype, np.integer):
    return array.astype(int).tolist()
  rounded = np.round(array.astype(float), 3)
  return np.where(np.isnan(rounded), None, rounded).tolist()


def _write_atomically(path, content):
  temporary = path + ".tmp"
  with open(temporary, "wb" if isinstance(content, bytes) else "w") as file:
    file.write(content)
  os.replace(temporary, path)
