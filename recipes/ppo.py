"""PPO on the swinging-gate task: the training loop shared by the reward recipes.

    python recipes/ppo_sync.py                 # the thesis's sync reward
    python recipes/ppo_sync.py --help          # every option
    python recipes/ppo_sync.py --resume runs/ppo_sync_s0/checkpoint.pt

Read top to bottom: options -> envs and networks -> PPO loss and GAE ->
(resume) -> loop: collect (joining batches at the full ranges), GAE,
minibatch epochs, learning-rate schedule, observation statistics, the late
actors' mean (--average-actor-last), logging, evaluation, checkpoints.
"""

import argparse
import dataclasses
import os
import shutil
import signal
import sys
import time

import numpy as np
import torch
import tqdm
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from torchrl.record.loggers import CSVLogger, WandbLogger

from agile_rl.envs import find_transforms, make_env
from agile_rl.envs.factory import load_start_state_dicts, start_state_dicts
from agile_rl.envs.initial_state import start_ranges
from agile_rl.envs.termination import MAX_EPISODE_STEPS
from agile_rl.evaluation import run_episodes, summarize
from agile_rl.objectives.averaging import WeightAverage
from agile_rl.objectives.bounds import bounds_loss, share_beyond
from agile_rl.objectives.checkpoint import (load_checkpoint, save_checkpoint,
                                             set_aside_scalars_after)
from agile_rl.objectives.config import VALUES_BEFORE_OPTION, PPOConfig
from agile_rl.objectives.curriculum import CURRICULA
from agile_rl.objectives.kl import LastGaussian, gaussian_kl
from agile_rl.objectives.networks import GaussianHead
from agile_rl.objectives.policy import (DeterministicPolicy, build_actor_critic,
                                        write_policy)
from agile_rl.objectives.rollback import (LevelRollback, restore_training_state,
                                          training_state)
from agile_rl.objectives.values import write_state_values
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS
from agile_rl.transforms.rewards import GatePassage, TargetAfterPassage


def parse_args(recipe, argv=None, **defaults):
  """A `PPOConfig` from the command line: one --flag per field, with its doc."""
  parser = argparse.ArgumentParser(prog=f"python recipes/{recipe}.py",
                                   description=__doc__.splitlines()[0])
  docs = _field_docs()
  for field in dataclasses.fields(PPOConfig):
    default = defaults.get(field.name, field.default)
    flag = "--" + field.name.replace("_", "-")
    if isinstance(default, bool):
      parser.add_argument(flag, type=_boolean, default=default, metavar="BOOL",
                          help=f"{docs.get(field.name, '')} (default {default})")
    elif isinstance(default, tuple):
      parser.add_argument(flag, type=type(default[0]), nargs="+",
                          default=list(default),
                          help=f"{docs.get(field.name, '')} (default {default})")
    else:
      parser.add_argument(flag, type=type(default), default=default,
                          help=f"{docs.get(field.name, '')} (default {default!r})")
  parser.add_argument("--resume", default=None, metavar="PATH",
                      help="continue the run of this checkpoint")
  args = vars(parser.parse_args(argv))
  resume = args.pop("resume")
  args = {k: tuple(v) if isinstance(v, list) else v for k, v in args.items()}
  try:
    config = PPOConfig(**args)
  except ValueError as error:
    parser.error(str(error))
  return config, resume


def make_curriculum(config):
  """The start-state curriculum of `config.curriculum`, or None for "none"
  (also used by recipes/replay_rollback.py to replay a run's windows)."""
  if config.curriculum == "none":
    return None
  options = ({"ghost_gate": config.curriculum_ghost_gate,
              "ghost_widening": config.curriculum_ghost_widening,
              "widen_to": (None if config.curriculum_widen_to == "none"
                           else config.curriculum_widen_to)}
             if config.curriculum == "start_state" else {})
  return CURRICULA[config.curriculum](
      config.ranges, start=config.curriculum_start, step=config.curriculum_step,
      promote_at=config.curriculum_promote_at,
      demote_at=config.curriculum_demote_at,
      patience=int(-(-config.curriculum_patience_frames // config.frames_per_batch)),
      judge_from=config.curriculum_judge_from,
      min_stay=int(-(-config.curriculum_min_stay_frames // config.frames_per_batch)),
      min_stay_levels=tuple(config.curriculum_min_stay_levels),
      # the episodes that end in the first 700 steps after a promotion
      # began at the previous level: not counted
      settle=-(-MAX_EPISODE_STEPS // config.horizon), **options)


def train(config, resume=None, recipe="ppo"):
  """Trains PPO with `config`; returns the run's folder."""
  # ppo_sync.py -> ppo_sync_s0; recipes/ppo.py itself names the reward.
  prefix = recipe if recipe != "ppo" else f"ppo_{config.reward}"
  run_name = config.run_name or f"{prefix}_s{config.seed}"
  run_dir = os.path.join(config.run_dir, run_name)
  os.makedirs(run_dir, exist_ok=True)
  torch.manual_seed(config.seed)
  np.random.seed(config.seed)
  # Subnormal floats (|x| < 1.2e-38) take the CPU's slow path: in the first
  # iterations they made the float32 update of ppo_sync_plus with
  # --mirror-symmetric true 1.8x slower (3.3 s against 1.8 s an iteration).
  # Flushing them to zero changes no value above 1.2e-38.
  torch.set_flush_denormal(True)

  # --- envs and networks -----------------------------------------------------
  env = make_env(config.num_envs, config.num_workers, reward=config.reward,
                 gate_bonus=config.gate_bonus, rate_loop=config.rate_loop,
                 rate_d_gains=config.rate_d_gains,
                 yaw_rate_max=config.yaw_rate_max,
                 passage_opening=config.passage_opening,
                 passage_full_speed=config.passage_full_speed,
                 passage_max_speed=config.passage_max_speed,
                 sync_before_passage=config.sync_before_passage,
                 ranges=config.ranges, seed=config.seed,
                 staggered_start=config.staggered_start,
                 hide_gate_after_passage=config.hide_gate_after_passage)
  # Beyond the thesis: widen the start ranges as the policy succeeds.
  curriculum = make_curriculum(config)
  passages = find_transforms(env, GatePassage)
  gated_targets = find_transforms(env, TargetAfterPassage)
  def training_ranges(ranges):
    # --close-start-share: more of the starts near the gate, where the
    # passages miss most, once the swings are all there (run 22b)
    if config.close_start_share and (curriculum is None or curriculum.progress >= 1.0):
      return dataclasses.replace(start_ranges(ranges),
                                 close_start_share=config.close_start_share,
                                 close_start_depth=config.close_start_depth)
    return ranges
  action_head = None  # made with the networks below, at the first level's floor
  def apply_curriculum():
    # --widened-train-share: part of the simulations back on the train
    # ranges once the rest has widened all the way
    narrow_share = config.widened_train_share if curriculum.done else 0.0
    env.base_env.set_ranges(training_ranges(curriculum.ranges),
                            training_ranges(config.ranges) if narrow_share else None,
                            narrow_share)
    if action_head is not None:  # --action-std-min-until-level
      action_head.std_min = config.action_std_min_at(curriculum.level)
    env.base_env.set_gate_solid_fraction(curriculum.gate_solid_fraction)
    if config.curriculum_ghost_target:  # the target pulls through a ghost ring
      for target in gated_targets:
        target.gated = curriculum.gate_solid_fraction > 0
    if config.curriculum_passage_opening:  # narrows in step with the levels
      widening = (curriculum.widening  # only start_state curricula widen
                  if config.curriculum_widening_passage_opening else 0.0)
      opening = config.passage_opening_at(curriculum.progress, widening)
      for passage in passages:
        passage.opening = opening
  def apply_late_passage_opening(frames):
    # --late-passage-opening: a margin inside the bonus sphere for the
    # budget's last share (after apply_curriculum, which it overrides)
    opening = config.late_passage_opening_at(frames)
    if opening is not None:
      for passage in passages:
        passage.opening = opening
  # --curriculum-rollback-below: back to a level's best policy after a collapse
  rollback = (LevelRollback(config.curriculum_rollback_below,
                            config.curriculum_rollback_min_best,
                            keep=config.curriculum_rollback_to)
              if curriculum is not None and config.curriculum_rollback_below else None)
  if curriculum is not None:
    apply_curriculum()
  elif config.close_start_share:
    env.base_env.set_ranges(training_ranges(config.ranges))
  actor, critic, observation_norm = build_actor_critic(config)
  value_norm = critic.module.value_norm  # None without normalize_value
  action_head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
  if config.compile_networks:  # in place: parameters and state dicts stay the same
    action_head.compile()
    critic.module.compile()
  current_gaussian = LastGaussian(action_head)  # what the loss's pass computed
  # --average-actor-last: the mean of the last updates' actors, averaged.pt
  actor_average = WeightAverage() if config.average_actor_last else None

  # --- PPO loss and GAE ------------------------------------------------------
  loss_module = ClipPPOLoss(
      actor, critic, clip_epsilon=config.clip_epsilon,
      entropy_bonus=config.entropy_coeff > 0,
      entropy_coeff=config.entropy_coeff or None,
      critic_coeff=config.critic_coeff, loss_critic_type="l2",
      normalize_advantage=config.normalize_advantage)
  # GAE bootstraps through truncations ("truncated": 700 steps) and not
  # through crashes ("terminated"). By default it reads the values that
  # write_state_values computes in one critic pass instead of two.
  one_pass = config.gae_value_passes == 1
  per_minibatch = config.lr_adapt_every == "minibatch"
  advantage = GAE(gamma=config.gamma, lmbda=config.lmbda,
                  value_network=None if one_pass else critic, average_gae=False)
  optimizer = torch.optim.Adam(loss_module.parameters(), lr=config.lr)
  update_keys = {*loss_module.in_keys, *actor.in_keys, *critic.in_keys,
                 loss_module.tensor_keys.advantage, loss_module.tensor_keys.value_target,
                 "loc", "scale"}  # the collecting policy's Gaussian, for gaussian_kl
  actor_parameters = list(actor.parameters())
  critic_parameters = list(critic.parameters())
  lr = config.lr
  iteration = frames = evaluations = 0
  wall_time = 0.0  # seconds of this run, over resumes
  best_success = -1.0

  if resume:
    state = load_checkpoint(resume, config)
    # Options that differ from the checkpoint's (flags, or recipe defaults
    # changed since) take effect from here on: say which.
    plain = lambda value: list(value) if isinstance(value, (list, tuple)) else value
    changed = [f"{name} {plain(state['config'][name])!r} -> {plain(value)!r}"
               for name, value in config.to_dict().items()
               if name in state["config"] and plain(state["config"][name]) != plain(value)]
    # options added since the checkpoint was written: its run had their
    # defaults, or what came before them
    earlier = {**PPOConfig().to_dict(), **VALUES_BEFORE_OPTION}
    changed += [f"{name} (new since the checkpoint) {plain(value)!r}"
                + (f" (its run had {earlier[name]!r})" if name in VALUES_BEFORE_OPTION else "")
                for name, value in config.to_dict().items()
                if name not in state["config"] and plain(value) != plain(earlier[name])]
    if changed:
      print(f"resumed with {'; '.join(changed)}", file=sys.stderr)
    actor.load_state_dict(state["actor"])
    critic.load_state_dict(state["critic"])
    optimizer.load_state_dict(state["optimizer"])
    iteration, frames, lr = state["iteration"], state["frames"], state["lr"]
    best_success = state.get("best_success", -1.0)
    wall_time = state.get("wall_time", 0.0)
    evaluations = state.get("evaluations", 0)
    moved = set_aside_scalars_after(run_dir, frames)
    if moved:
      print(f"moved {moved} csv rows past the checkpoint's {frames} frames to "
            "scalars/**/*.csv.dropped (the run stopped between checkpoints)",
            file=sys.stderr)
    if curriculum is not None and "curriculum" in state:
      curriculum.load_state_dict(state["curriculum"])
      apply_curriculum()
    if rollback is not None and "rollback" in state:
      rollback.load_state_dict(state["rollback"])
    if actor_average is not None and "actor_average" in state:
      actor_average.load_state_dict(state["actor_average"])
    elif actor_average is not None and config.averages_actor_at(frames):
      print(f"the checkpoint holds no actor average: averaged.pt averages "
            f"from {frames:,} frames on", file=sys.stderr)
    # The envs' start-state samplers, kept gate angles and clocks: the resumed
    # run draws the starts the interrupted one would have, and every episode
    # restarts but ends when the interrupted one would have, so the
    # episodes do not all end together 700 steps later (a wave that skews
    # the training rates and the curriculum's window; run 18a).
    if "start_states" in state:
      try:
        load_start_state_dicts(env.base_env, state["start_states"])
      except ValueError as error:  # resumed with other num_envs/num_workers/seed
        # random clocks, not all at 0: else the episodes end in waves (66c)
        env.base_env.stagger_clocks()
        tqdm.tqdm.write(f"start states drawn afresh, episode clocks "
                        f"staggered: {error}")
      if curriculum is not None:  # the first episodes are cut short either way
        curriculum.restart_window()
    torch.set_rng_state(state["torch_rng"])

  def checkpoint(path):
    save_checkpoint(path, {
        "config": config.to_dict(), "actor": actor.state_dict(),
        "critic": critic.state_dict(), "optimizer": optimizer.state_dict(),
        "iteration": iteration, "frames": frames, "lr": lr,
        "best_success": best_success, "torch_rng": torch.get_rng_state(),
        "wall_time": wall_time, "evaluations": evaluations,
        "start_states": start_state_dicts(env.base_env),
        **({"curriculum": curriculum.state_dict()} if curriculum else {}),
        **({"rollback": rollback.state_dict()} if rollback else {}),
        **({"actor_average": actor_average.state_dict()}
           if actor_average is not None else {}),
        **({"wandb_id": wandb_id} if wandb_id else {})})

  def write_averaged_policy(path):
    write_policy(path, {"config": config.to_dict(),
                        "actor": actor_average.averaged_state_dict(),
                        "frames": frames, "iteration": iteration},
                 provenance={"averaged_updates": actor_average.count,
                             "averaged_from_frames": actor_average.first_step,
                             "averaged_to_frames": actor_average.last_step})

  # --- logging ------------------------------------------------------------------
  wandb_id = None
  if config.logger == "wandb":
    os.environ.setdefault("WANDB_MODE", "offline")  # no account, no network
    # A resume logs into the checkpoint's wandb run: offline, its folders
    # share the id, and `wandb sync` uploads them in order into one run.
    logger = WandbLogger(exp_name=run_name, save_dir=run_dir,
                         id=state.get("wandb_id") if resume else None,
                         project="agile_rl", offline=os.environ["WANDB_MODE"] == "offline",
                         config=config.to_dict(), resume="allow" if resume else None)
    wandb_id = logger.experiment.id
  else:
    logger = CSVLogger(exp_name=run_name, log_dir=config.run_dir)
  # Always a csv beside it, for plots without wandb.
  csv = CSVLogger(exp_name=run_name, log_dir=config.run_dir) \
      if config.logger != "csv" else None

  def log(values, step):
    for name, value in values.items():
      logger.log_scalar(name, value, step=step)
      if csv is not None:
        csv.log_scalar(name, value, step=step)

  # Ctrl-C and SIGTERM end the loop after the current iteration, with a checkpoint.
  stop = {"requested": False}
  def request_stop(signum, frame):
    stop["requested"] = True
  previous_handlers = {s: signal.signal(s, request_stop)
                       for s in (signal.SIGINT, signal.SIGTERM)}

  collector = Collector(env, actor, frames_per_batch=config.frames_per_batch,
                        total_frames=max(config.total_frames - frames, 1),
                        exploration_type=ExplorationType.RANDOM,
                        auto_register_policy_transforms=False)
  progress = tqdm.tqdm(total=config.total_frames, initial=frames, unit="frames",
                       dynamic_ncols=True)
  checkpoint_path = os.path.join(run_dir, "checkpoint.pt")
  def batches_per_update():
    # --full-ranges-batches: more samples per update once the curriculum has
    # widened to the full ranges, where the aim must hold (runs 19d-20b),
    # from --full-ranges-batches-from on (up to --full-ranges-batches-until),
    # or at a level held for --full-ranges-batches-after-frames (a stall)
    stall = config.full_ranges_batches_after_frames
    progress = curriculum.progress if curriculum is not None else 1.0
    joined = (progress >= 1 - 1e-9
              or (config.full_ranges_batches_from - 1e-9 <= progress
                  < config.full_ranges_batches_until - 1e-9)
              or (stall > 0 and curriculum.batches_at_level
                  * config.frames_per_batch >= stall))
    return config.full_ranges_batches if joined else 1
  def passed_multiple(n, joined):  # of n collected batches, in this update
    return iteration // n > (iteration - joined) // n
  apply_late_passage_opening(frames)  # a resume inside its share, or a share of 1
  pending = []  # collected batches not yet trained on
  start = time.perf_counter()
  try:
    for batch in collector:
      iteration += 1
      frames += batch.numel()
      last = frames >= config.total_frames
      apply_late_passage_opening(frames)  # for the batches collected from here on
      pending.append(batch)
      if len(pending) < batches_per_update() and not (last or stop["requested"]):
        continue  # the same policy collects the next stretch of time
      # consecutive [num_envs, horizon] batches: one [num_envs, k * horizon]
      joined = len(pending)
      batch = pending[0] if joined == 1 else torch.cat(pending, dim=-1)
      pending = []
      collected = time.perf_counter()

      # --- GAE, then minibatch epochs --------------------------------------
      with torch.no_grad():
        advantage(write_state_values(critic, batch) if one_pass else batch)
      if value_norm is not None:
        # rl-games: the statistics take in this batch's targets before the
        # epochs; the value loss is then that of normalised values
        value_norm.update(batch["value_target"])
        value_scale = 1.0 / (value_norm.var.item() + value_norm.eps)
      else:
        value_scale = 1.0
      # Minibatches of what the loss reads only: indexing the whole batch
      # (57 leaves: raw keys, reward terms, episode records) took about as
      # long as the loss and its backward pass.
      # the collecting policy's means deep in the tanh: a stall (run 33a)
      loc_beyond_bound = share_beyond(batch["loc"], config.action_loc_bound)
      data = batch.select(*update_keys, strict=False).reshape(-1)
      kls, sampled_kls, losses = [], [], {"objective": [], "critic": [], "bounds": []}
      grad_norms = {"actor": [], "critic": []}  # before clipping
      for _ in range(config.epochs):
        for index in torch.randperm(data.numel()).split(config.minibatch_size * joined):
          minibatch = data[index]
          out = loss_module(minibatch)
          total = out["loss_objective"] + out["loss_critic"] * value_scale
          if "loss_entropy" in out.keys():
            total = total + out["loss_entropy"]
          if config.bounds_loss_coeff:  # the loss's pass computed this loc
            bounds = bounds_loss(current_gaussian.loc_in_graph, config.action_loc_bound)
            total = total + config.bounds_loss_coeff * bounds
            losses["bounds"].append(bounds.item())
          sampled_kls.append(out["kl_approx"].item())
          if config.kl_estimate == "analytic":  # before the step, as rl-games
            kls.append(gaussian_kl(minibatch["loc"], minibatch["scale"],
                                   current_gaussian.loc, current_gaussian.scale).item())
          else:
            kls.append(sampled_kls[-1])
          optimizer.zero_grad()
          total.backward()
          groups = (actor_parameters, critic_parameters)
          norms = [torch.nn.utils.get_total_norm(
              [p.grad for p in group if p.grad is not None]) for group in groups]
          if config.clip_grad_separately:
            for group, norm in zip(groups, norms):
              torch.nn.utils.clip_grads_with_norm_(group, config.max_grad_norm, norm)
          else:  # the joint norm of the two
            torch.nn.utils.clip_grads_with_norm_(
                actor_parameters + critic_parameters, config.max_grad_norm,
                torch.linalg.vector_norm(torch.stack(norms)))
          optimizer.step()
          if per_minibatch:  # rl-games' "legacy" schedule
            # the next epoch measures these samples' KL from this policy
            data["loc"][index] = current_gaussian.loc
            data["scale"][index] = current_gaussian.scale
            lr = config.adapted_lr(lr, kls[-1], frames)
            for group in optimizer.param_groups:
              group["lr"] = lr
          grad_norms["actor"].append(norms[0].item())
          grad_norms["critic"].append(norms[1].item())
          losses["objective"].append(out["loss_objective"].item())
          losses["critic"].append(out["loss_critic"].item())
      kl = float(np.mean(kls))
      kl_target = config.kl_target_at(frames)
      if not per_minibatch:  # rl-games' adaptive rate, once per update
        lr = config.adapted_lr(lr, kl, frames)
        for group in optimizer.param_groups:
          group["lr"] = lr
      # Observation statistics change the policy, so they move after the
      # update (in place): the next batch is collected and trained with the
      # same statistics, and its first minibatch starts at KL ~ 0.
      if config.normalize_observations:
        observation_norm.update(batch["observation"])
      if actor_average is not None and config.averages_actor_at(frames):
        actor_average.update(actor.state_dict(), frames)
      updated = time.perf_counter()
      wall_time += updated - start

      # --- logging -------------------------------------------------------------
      ended = batch["next", "done"].squeeze(-1)
      outcomes = batch["next", "episode", "outcome"].squeeze(-1)
      outcome = outcomes[ended]
      with torch.no_grad():  # the scale the policy samples with, floor included
        action_std = action_head.std()
      values = {
          "train/env_steps_per_s": batch.numel() / (updated - start),
          "train/update_share": (updated - collected) / (updated - start),
          "train/kl": kl, "train/kl_first_minibatch": kls[0],
          "train/kl_sampled": float(np.mean(sampled_kls)),
          "train/kl_target": kl_target,
          "train/lr": lr, "train/loss_objective": float(np.mean(losses["objective"])),
          "train/loss_critic": float(np.mean(losses["critic"])),  # reward units²
          "train/loc_beyond_bound": loc_beyond_bound,
          "train/grad_norm_actor": float(np.mean(grad_norms["actor"])),
          "train/grad_norm_critic": float(np.mean(grad_norms["critic"])),
          # entropy of the Gaussian before squashing [nats]: 4 log-stds + const
          "train/entropy": (action_std.log().sum() + 2 * np.log(2 * np.pi * np.e)).item(),
          "train/action_std": action_std.mean().item(),
          "train/value_target_mean": batch["value_target"].mean().item(),
          "train/value_target_std": batch["value_target"].std().item(),
          "train/reward": batch["next", "reward"].mean().item(),
          "train/episodes_ended": int(ended.sum()),
          "train/batches_joined": joined,  # collected batches in this update
          "train/wall_time_s": wall_time,
      }
      if losses["bounds"]:
        values["train/loss_bounds"] = float(np.mean(losses["bounds"]))
      for name in batch["next", "reward_terms"].keys():
        values[f"train/reward_{name}"] = batch["next", "reward_terms", name].mean().item()
      if ended.any():
        values.update({
            "train/success_rate": (outcome == SUCCESS).float().mean().item(),
            "train/crashed_rate": (outcome == CRASHED).float().mean().item(),
            "train/not_passed_rate": (outcome == NOT_PASSED).float().mean().item(),
            "train/episode_return": batch["next", "episode", "return"][ended].mean().item(),
            "train/episode_length": batch["next", "episode", "step_count"][ended].float().mean().item(),
        })
      if curriculum is not None:
        # while the gate is solid in a part of the simulations, that part
        # judges the level (the ghost gate's successes come without risk)
        partly_solid = 0 < curriculum.gate_solid_fraction < 1
        judged = ended
        if partly_solid:
          judged = ended & torch.as_tensor(env.base_env.gate_solid)[:, None]
        if curriculum.judge_from:  # the level's faster swings only
          judged = judged & curriculum.judges(
              batch["next", "episode", "start_gate_angle"].squeeze(-1))
          if judged.any():
            values["train/success_rate_judged"] = (
                (outcomes[judged] == SUCCESS).float().mean().item())
        judged_success = outcomes[judged] == SUCCESS
        values["train/episodes_judged"] = int(judged.sum())
        if partly_solid and judged.any():
          values["train/success_rate_solid_gate"] = judged_success.float().mean().item()
        if curriculum.update(judged_success.sum(), judged.sum(), batches=joined):
          apply_curriculum()
          apply_late_passage_opening(frames)
        if rollback is not None and not curriculum.done:
          kept = rollback.observe(
              curriculum.level, curriculum.window_rate, curriculum.window_full,
              lambda: training_state(actor, critic, optimizer, lr))
          if kept is not None:
            lr = restore_training_state(kept, actor, critic, optimizer)
            # the episodes in flight began with the collapsed policy
            curriculum.restart_window()
            tqdm.tqdm.write(f"rollback {rollback.rollbacks} at {frames} frames: level "
                            f"{curriculum.level} back to its "
                            + ("promotion" if rollback.keep == "promotion" else "best window")
                            + f" (best window {rollback.best_rate:.1%})")
          values["train/rollbacks"] = rollback.rollbacks
          values["train/level_best_window_rate"] = max(rollback.best_rate, 0.0)
        values["train/curriculum_level"] = curriculum.level
        values["train/curriculum_gate_angle"] = curriculum.gate_angle_bound
        values["train/curriculum_gate_collides"] = float(curriculum.gate_collides)
        values["train/curriculum_gate_solid_fraction"] = curriculum.gate_solid_fraction
        if config.widened_train_share:  # 0 until the widening is done
          values["train/train_ranges_share"] = env.base_env.narrow_share
        if passages:
          values["train/passage_opening"] = passages[0].opening
      if config.close_start_share:  # what the env draws from, 0 until in use
        values["train/close_start_share"] = env.base_env.task.ranges.close_start_share
      log(values, frames)
      progress.update(batch.numel())
      progress.set_postfix(steps_per_s=f"{values['train/env_steps_per_s']:,.0f}",
                           success=f"{values.get('train/success_rate', 0):.1%}")

      # --- evaluation and checkpoints -------------------------------------------
      if config.eval_every and (passed_multiple(config.eval_every, joined) or last):
        evaluations += 1
        video = (config.eval_video_every > 0
                 and evaluations % config.eval_video_every == 0)
        result, paths = evaluate(DeterministicPolicy(actor), config,
                                 trajectories=1 if video else 0)
        log({f"eval/{k}": v for k, v in result.items()}, frames)
        if video:
          log_video(paths, os.path.join(run_dir, "videos", f"eval_{frames}.gif"),
                    logger if config.logger == "wandb" else None, frames)
        if result["success_rate"] > best_success:
          best_success = result["success_rate"]
          checkpoint(os.path.join(run_dir, "best.pt"))
        if actor_average is not None and actor_average.count:
          with actor_average.swapped_in(actor):  # the same starts as the run's own
            averaged, _ = evaluate(DeterministicPolicy(actor), config)
          log({f"eval_averaged/{k}": v for k, v in averaged.items()}, frames)
      if (passed_multiple(config.checkpoint_every, joined) or last
          or stop["requested"]):
        checkpoint(checkpoint_path)
        if actor_average is not None and actor_average.count:
          write_averaged_policy(os.path.join(run_dir, "averaged.pt"))
          if last:
            tqdm.tqdm.write(f"averaged.pt: the mean actor of the last "
                            f"{actor_average.count} updates, "
                            f"{actor_average.first_step:,} to {frames:,} frames")
        if config.keep_checkpoints:  # a copy: serialised once
          kept = os.path.join(run_dir, "checkpoints", f"{frames:012d}.pt")
          os.makedirs(os.path.dirname(kept), exist_ok=True)
          shutil.copyfile(checkpoint_path, kept)
      wall_time += time.perf_counter() - updated
      start = time.perf_counter()
      if stop["requested"]:
        print(f"\nstopped at {frames} frames; resume with --resume {checkpoint_path}",
              file=sys.stderr)
        break
  finally:
    for s, handler in previous_handlers.items():
      signal.signal(s, handler)
    progress.close()
    collector.shutdown()
    if config.logger == "wandb":
      import wandb
      wandb.finish()
  return run_dir


def evaluate(policy, config, trajectories=0):
  """`config.eval_episodes` deterministic episodes, both start parts redrawn
  every episode, the same starts at every evaluation (seed + 1): the rates
  of a run's evaluations differ by the policy only. Returns (scalars, paths)."""
  result = run_episodes(policy, config.eval_episodes, ranges=config.ranges,
                        seed=config.seed + 1, reward=config.reward,
                        num_envs=config.eval_episodes, trajectories=trajectories,
                        rate_loop=config.rate_loop, gate_bonus=config.gate_bonus,
                        rate_d_gains=config.rate_d_gains,
                        yaw_rate_max=config.yaw_rate_max,
                        hide_gate_after_passage=config.hide_gate_after_passage)
  summary = summarize(result["episodes"])
  scalars = {f"{name}_rate": summary[name]["rate"]
             for name in ("success", "crashed", "not_passed", "strict_success")}
  scalars.update(episode_return=summary["mean_return"],
                 episode_length=summary["mean_episode_length"],
                 median_closest_gate_distance=summary["median_closest_gate_distance"],
                 median_final_distance=summary["median_final_distance"],
                 episodes=summary["episodes"])
  return scalars, result["trajectories"]


def log_video(paths, gif_path, wandb_logger, step):
  """Renders the recorded evaluation episode to `gif_path` and logs it to
  wandb; notes and skips it when rendering is off (MUJOCO_GL=disable)."""
  from agile_rl.evaluation.video import render_trajectories, write_gif
  try:
    frames = render_trajectories(paths["qpos"], episodes=1, every=4,
                                 width=240, height=180)
  except RuntimeError as error:  # no OpenGL back end
    tqdm.tqdm.write(f"no evaluation video: {error}")
    return
  write_gif(frames, gif_path, fps=15)
  if wandb_logger is not None:
    import wandb
    # A file path: wandb copies the gif as is (raw frames would need moviepy).
    # log_scalar is the logger's public way to put any wandb value at a step.
    wandb_logger.log_scalar("eval/video", wandb.Video(gif_path, format="gif"),
                            step=step)


def _field_docs():
  """Each PPOConfig field's docstring, for --help."""
  import ast
  import inspect
  from agile_rl.objectives import config as module
  tree = ast.parse(inspect.getsource(module))
  docs, body = {}, next(n for n in tree.body if isinstance(n, ast.ClassDef)).body
  for node, after in zip(body, body[1:]):
    if (isinstance(node, ast.AnnAssign) and isinstance(after, ast.Expr)
        and isinstance(after.value, ast.Constant)):
      # argparse formats help with %: a literal percent sign must be doubled.
      docs[node.target.id] = " ".join(after.value.value.split()).replace("%", "%%")
  return docs


def _boolean(text):
  if text.lower() in ("1", "true", "yes"):
    return True
  if text.lower() in ("0", "false", "no"):
    return False
  raise argparse.ArgumentTypeError(f"{text!r}; allowed values: true, false")


def main(recipe, **defaults):
  config, resume = parse_args(recipe, **defaults)
  train(config, resume, recipe)


if __name__ == "__main__":
  main("ppo")
