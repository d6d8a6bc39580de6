"""The thesis's figures (4.1 to 4.5) from training logs and evaluation files, as PNG.

- `learning_curves`: deterministic evaluation success and training return
  against env steps, mean and spread over seeds, one colour per reward (4.1).
- `trajectory_figure`: 3-D drone paths coloured by speed, with the gate's
  start pose (4.2).
- `success_heatmaps`: success rate over gate start angle against the start's
  gate-drone x distance, y offset and z offset (4.3, 4.4).
- `position_figure`: gate and drone x, y, z over time, traversal marked (4.5).
"""

import csv
import os

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from agile_rl.envs.initial_state import DRONE_NOMINAL_POSITION  # noqa: E402
from agile_rl.envs.swinging_gate import HINGE_POSITION, RING_DIAMETER  # noqa: E402
from agile_rl.envs.termination import MAX_EPISODE_STEPS  # noqa: E402
from agile_rl.transforms.episode import GATE_PLANE_X, SUCCESS  # noqa: E402

CONTROL_RATE = 60.0
"""Control steps per second [Hz]."""
COLOURS = {"ppo_target": "tab:blue", "ppo_sparse": "tab:orange",
           "ppo_sync": "tab:green", "ppo_sync_plus": "tab:red"}

ANGLE_BINS = np.arange(0, 91, 15)  # |theta0| [deg]
DISTANCE_BINS = np.arange(0.5, 6.01, 0.5)  # gate x - drone x at the start [m]
OFFSET_BINS = np.arange(-2.0, 2.01, 0.5)  # drone start y or z minus nominal [m]


def read_scalar(run_dir, name):
  """(steps, values) of a csv scalar runs/<run>/scalars/<name>.csv."""
  path = os.path.join(run_dir, "scalars", f"{name}.csv")
  with open(path) as file:
    rows = [(float(step), float(value)) for step, value in csv.reader(file)]
  rows = sorted(dict(rows).items())  # a resumed run may repeat a step
  return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


def seeds_on_common_steps(series):
  """[(steps, values) per seed] -> (steps, values [seeds, steps]): every seed
  interpolated on the longest seed's steps up to the shortest seed's last
  step, where all seeds have data (no seed extrapolated past its end)."""
  steps = max((s for s, _ in series), key=lambda s: s[-1])
  steps = steps[steps <= min(s[-1] for s, _ in series)]
  return steps, np.stack([np.interp(steps, s, v) for s, v in series])


def learning_curves(runs, path, curves=(("eval/success_rate", "evaluation success (deterministic)"),
                                        ("train/episode_return", "training episode return"))):
  """Fig. 4.1. `runs`: {label (a recipe, e.g. "ppo_sync"): [run folders, one
  per seed]}.
  Mean over seeds and their min-max band, on the longest seed's steps, up to
  the shortest seed's last step: a stopped run is not held at its last value.
  Past that, the longer seeds' own curves go on, thin. Evaluations of a
  run's averaged actor (`eval_averaged/*`, --average-actor-last), where
  logged, are drawn dashed."""
  figure, axes = plt.subplots(1, len(curves), figsize=(6 * len(curves), 4))
  # other runs (ablations) take the tab10 colours the recipes do not use
  spare = iter([f"tab:{c}" for c in ("purple", "brown", "pink", "gray", "olive",
                                     "cyan")] * 3)
  colours = {label: COLOURS.get(label) or next(spare) for label in runs}
  for axis, (name, title) in zip(np.atleast_1d(axes), curves):
    for label, folders in runs.items():
      series = [read_scalar(folder, name) for folder in folders]
      steps, values = seeds_on_common_steps(series)
      colour = colours[label]
      seeds = f"{len(folders)} seed{'s' * (len(folders) > 1)}"
      axis.plot(steps / 1e6, values.mean(0), color=colour, label=f"{label} ({seeds})")
      if len(folders) > 1:
        axis.fill_between(steps / 1e6, values.min(0), values.max(0),
                          color=colour, alpha=0.25)
      for s, v in series:
        beyond = s >= steps[-1]
        if beyond.sum() > 1:
          axis.plot(s[beyond] / 1e6, v[beyond], color=colour, linewidth=0.8, alpha=0.6)
      # --average-actor-last: the averaged actor's evaluations, dashed
      averaged = name.replace("eval/", "eval_averaged/", 1)
      shown = [f for f in folders if name.startswith("eval/") and
               os.path.isfile(os.path.join(f, "scalars", f"{averaged}.csv"))]
      for i, folder in enumerate(shown):
        s, v = read_scalar(folder, averaged)
        axis.plot(s / 1e6, v, color=colour, linestyle="--", marker=".",
                  label=f"{label}, averaged actor" if i == 0 else None)
    axis.set_xlabel("env steps [M]")
    axis.set_title(title)
    axis.grid(alpha=0.3)
    axis.legend()
  return _save(figure, path)


def trajectory_figure(trajectories, path, episodes=8, title=""):
  """Fig. 4.2: drone paths (m, world) coloured by speed (m/s); the gate at
  its start pose (ring and bar) in grey."""
  figure = plt.figure(figsize=(7, 6))
  axis = figure.add_subplot(projection="3d")
  positions = trajectories["drone_position"][:episodes]
  speeds = np.linalg.norm(trajectories["drone_linear_velocity"][:episodes], axis=-1)
  top = np.nanmax(speeds) if np.isfinite(speeds).any() else 1.0
  scatter = None
  for position, speed, gate in zip(positions, speeds, trajectories["gate_position"]):
    keep = np.isfinite(position).all(-1)
    scatter = axis.scatter(*position[keep].T, c=speed[keep], cmap="viridis",
                           vmin=0, vmax=top, s=2)
    _draw_gate(axis, gate[0])
  axis.scatter(*DRONE_NOMINAL_POSITION, color="black", marker="x", s=20)
  axis.set_xlabel("x [m]")
  axis.set_ylabel("y [m]")
  axis.set_zlabel("z [m]")
  axis.set_title(title)
  if scatter is not None:
    figure.colorbar(scatter, ax=axis, shrink=0.6, label="speed [m/s]")
  return _save(figure, path)


def success_heatmaps(episodes, path, title=""):
  """Figs. 4.3 and 4.4: success rate per bin of |gate start angle| (0-90°,
  15° bins) against the start's gate-drone x distance (0.5-6 m), y offset
  and z offset (0.5 m bins); empty bins blank, counts in each cell."""
  start = np.asarray(episodes["start_drone_position"], dtype=float)
  angle = np.degrees(np.abs(np.asarray(episodes["start_gate_angle"], dtype=float)))
  success = np.asarray(episodes["outcome"]) == SUCCESS
  columns = [("gate-drone x distance [m]", GATE_PLANE_X - start[:, 0], DISTANCE_BINS),
             ("y offset [m]", start[:, 1] - DRONE_NOMINAL_POSITION[1], OFFSET_BINS),
             ("z offset [m]", start[:, 2] - DRONE_NOMINAL_POSITION[2], OFFSET_BINS)]
  figure, axes = plt.subplots(1, 3, figsize=(17, 4.5))
  image = None
  for axis, (label, value, bins) in zip(axes, columns):
    total, _, _ = np.histogram2d(angle, value, bins=(ANGLE_BINS, bins))
    hits, _, _ = np.histogram2d(angle[success], value[success], bins=(ANGLE_BINS, bins))
    with np.errstate(invalid="ignore", divide="ignore"):
      rate = np.where(total > 0, hits / total, np.nan)
    image = axis.imshow(rate, origin="lower", aspect="auto", vmin=0, vmax=1,
                        cmap="RdYlGn", extent=(bins[0], bins[-1], 0, 90))
    for i in range(len(ANGLE_BINS) - 1):
      for j in range(len(bins) - 1):
        if total[i, j]:
          axis.text((bins[j] + bins[j + 1]) / 2, 7.5 + 15 * i, f"{int(total[i, j])}",
                    ha="center", va="center", fontsize=6)
    axis.set_xlabel(label)
    axis.set_ylabel("|gate start angle| [deg]")
  figure.colorbar(image, ax=axes, label="success rate")
  figure.suptitle(title)
  return _save(figure, path)


def position_figure(trajectories, episode_index, traversal_step, path, title=""):
  """Fig. 4.5: gate centre and drone x, y, z [m] over time [s] for one
  recorded episode, the traversal instant (first step within 0.1 m) marked."""
  drone = trajectories["drone_position"][episode_index]
  gate = trajectories["gate_position"][episode_index]
  keep = np.isfinite(drone).all(-1)
  time = np.arange(1, MAX_EPISODE_STEPS + 1)[keep] / CONTROL_RATE
  figure, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
  for axis, index, name in zip(axes, range(3), "xyz"):
    axis.plot(time, drone[keep, index], label="drone")
    axis.plot(time, gate[keep, index], label="gate centre", linestyle="--")
    if traversal_step is not None and traversal_step >= 0:
      axis.axvline(traversal_step / CONTROL_RATE, color="red", alpha=0.6,
                   label="traversal")
    axis.set_ylabel(f"{name} [m]")
    axis.grid(alpha=0.3)
  axes[0].legend(loc="upper right")
  axes[0].set_title(title)
  axes[-1].set_xlabel("time [s]")
  return _save(figure, path)


def _draw_gate(axis, ring_centre):
  angle = np.linspace(0, 2 * np.pi, 60)
  radius = RING_DIAMETER / 2
  axis.plot(np.full_like(angle, ring_centre[0]), ring_centre[1] + radius * np.cos(angle),
            ring_centre[2] + radius * np.sin(angle), color="grey", linewidth=1)
  bar = np.stack([HINGE_POSITION, ring_centre])
  axis.plot(*bar.T, color="grey", linewidth=1)


def _save(figure, path):
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  figure.savefig(path, dpi=110, bbox_inches="tight")
  plt.close(figure)
  return path
