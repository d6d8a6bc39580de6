"""The PPO configuration: the thesis's numbers (SPEC section 7) and every choice
it leaves open, each with its reason."""

import dataclasses
import typing
import warnings

from agile_rl.objectives.rollback import LevelRollback


# What runs did before an option existed, where that is not the option's
# default: a resumed checkpoint without the field ran with this.
VALUES_BEFORE_OPTION = {"kl_estimate": "sampled", "gae_value_passes": 2}
LR_MAX = 1e-2
"""Ceiling of the adaptive learning-rate schedule (rl-games')."""


@dataclasses.dataclass
class PPOConfig:
  # --- task -------------------------------------------------------------------
  reward: str = "sync"
  """Reward function: "target", "sparse" or "sync" (thesis section 3.3), or
  "sync_progress" (sync plus an approach term), "sync_passage" (that plus a
  graded term for a safe passage), "sync_velocity" (that plus a
  potential for matching the ring's sideways velocity), "sync_through"
  ("sync_passage" with r_target paid only after passing through the ring) or
  "sync_through_hover" ("sync_through" with the sync terms paid only before
  the passage) or "sync_through_held" ("sync_through" with the sync terms at
  their maximum after the passage), all beyond the thesis."""
  gate_bonus: float = 100.0
  """The one-time gate bonus (thesis: 100, two orders of magnitude above a
  step's terms)."""
  passage_opening: float = 0.205
  """Miss distance [m] at which the `GatePassage` term of "sync_passage",
  "sync_velocity" and "sync_through" pays nothing: 0.205 (the drone touches
  the ring) or less, down to the bonus sphere's 0.1 to ask for its precision."""
  passage_full_speed: float = 0.0
  """Crossing speed [m/s, world x] from which the `GatePassage` term pays in
  full; a slower passage earns min(1, v_x / passage_full_speed) of it, so
  that creeping through the plane, where the swinging ring hits a drone that
  does not move with it, is worth less than crossing fast. 0: any speed."""
  passage_max_speed: float = 0.0
  """Crossing speed [m/s, world x] above which the `GatePassage` term pays
  less, clamp(2 - v_x / passage_max_speed, 0, 1) of it: nothing from twice
  it on, so that a dash through the ring, which misses the moving opening
  by more and flips braking behind it, is worth less (docs/learning.md,
  session 56). 0: no limit."""
  sync_before_passage: float = 1.0
  """Factor [-] in [0, 1] on r_sync before the passage in reward
  "sync_through_held" (after it the terms are held at their maximum): below
  1, lingering in line with the ring without passing pays less (docs/
  learning.md 39c: 180 of such an episode's 197). 1: unscaled."""
  rate_loop: str = "control"
  """The CTBR rate loop: "control" (once per 60 Hz control step) or "physics"
  (at every physics substep, 240 Hz); see `make_env`."""
  rate_d_gains: typing.Tuple[float, ...] = (1.0, 1.0, 1.0)
  """D [-] of the rate law, eq. 3.1 (roll, pitch, yaw): SPEC's 1 gives time
  constants (1 + D) / P of 0.08 s for roll and pitch; 0 halves them, as fast
  as the thesis's printed law (its derivative acts on setpoint changes only)."""
  yaw_rate_max: float = 3.0
  """Yaw-rate setpoint [rad/s] at |a3| = 1 (SPEC's choice: 3). 0 holds the
  heading (beyond the thesis): the rate loop keeps the yaw rate at zero and
  the policy's a3 does nothing; the drone's collision shape is a sphere, so
  its heading matters only through the axes the policy's rates act on."""
  ranges: str = "train"
  """Start ranges of training: "train" or "test"."""
  seed: int = 0
  """Seed of the envs, the networks and the minibatch order."""

  # --- data ---------------------------------------------------------------------
  num_envs: int = 1024
  """Simulations: one process, MuJoCo's thread pool; fastest here (README, Performance)."""
  num_workers: int = 1
  """ParallelEnv workers: 1 on a small machine; more only with many cores."""
  horizon: int = 32
  """Control steps per env per iteration: 1024 x 32 = 32768 samples a batch (the
  thesis's 16 steps would halve that with 4x fewer envs than its 4096), and a
  longer stretch of each 700-step episode for GAE before bootstrapping."""
  full_ranges_batches: int = 1
  """Beyond the thesis: collected batches (num_envs x horizon each) per PPO
  update once the curriculum is at its full ranges (without a curriculum:
  throughout). k > 1 joins k consecutive batches along time before GAE, the
  batch a collection of k x horizon steps gives, and the minibatches grow k
  times (as many an epoch). 2 with the default 1024 x 32: 65536 samples an
  update, the thesis's 4096 x 16; from a 40 M checkpoint it rose to 89-91 %
  where 32768 fell (docs/learning.md, runs 19d-20b). eval_every and
  checkpoint_every still count collected batches, and so (since session 23)
  do the curriculum's patience and settling; its window counts updates."""
  full_ranges_batches_from: float = 1.0
  """The curriculum's progress, in [0, 1], from which full_ranges_batches
  applies: 1, once at the full ranges (the default); lower joins the
  batches from an earlier level on (docs/learning.md, 22c). Without a
  curriculum the batches are joined throughout either way."""
  full_ranges_batches_until: float = 1.0
  """The curriculum's progress, in [full_ranges_batches_from, 1], from which
  the updates go back to one batch until the full ranges, where they join
  again: with from 0.3 and until 0.6 (ppo_sync_plus's levels start at 0, so
  progress is the level) the levels 0.3-0.5 and the full ranges train on
  full_ranges_batches, the others on one. 1 (the default): no gap.
  For the levels where seed 2's policy fell with one batch and held with
  two (39d), without 40a's larger updates at every level."""
  full_ranges_batches_after_frames: int = 0
  """Beyond the thesis: env steps at one curriculum level (from its
  promotion) after which the updates join full_ranges_batches collected
  batches at that level too, until it changes; 0: never. For a level that
  stalls with the learning rate already at lr_min (run 24c: seed 1 held
  level 0.4 for the whole patience): the larger batch, which held the aim
  at the full ranges (runs 19d-20b), only where a level does not promote
  by itself, so the levels that do keep the cheaper updates. Measured once,
  3 M on seed 1's stalled path (25b against 25a, docs/learning.md): every
  level still held the patience, 28.3 % against 22.4 % at 40 M."""
  total_frames: int = 65_536_000
  """Env steps of the run; the default is the thesis's budget, 1000 iterations x
  4096 envs x 16 steps (ppo_sync_plus: 40,009,728, docs/learning.md run 19b)."""
  staggered_start: bool = False
  """After each simulation's first truncation, start its next episode at a
  random step of its 700-step clock (`BatchedGateEnv(staggered_start=True)`),
  so that episodes end spread out, not in waves of drones that began
  together."""

  # --- networks -------------------------------------------------------------
  actor_hidden: typing.Tuple[int, ...] = (256, 256, 128)
  """Hidden layers of the actor (thesis section 3.2.1)."""
  critic_hidden: typing.Tuple[int, ...] = (256, 256, 128)
  """Hidden layers of the critic, a separate MLP (thesis section 3.2.1)."""
  privileged_critic: bool = False
  """Beyond the thesis: the critic also sees the bonus memory and the gate's
  angle and rate (`networks.PRIVILEGED_KEYS`); the actor the observation only."""
  mirror_symmetric: bool = False
  """Beyond the thesis: an actor equivariant and a critic invariant under the
  task's y -> -y mirror (`agile_rl.objectives.symmetry`), each network the
  average over a state and its mirror image. Learned policies otherwise fly a
  still ring ~0.1 m to one side of its centre (docs/learning.md, run 11)."""
  hidden_dtype: str = "float32"
  """Precision of the hidden layers of both networks: "float32" (the thesis's
  trainer), or "bfloat16" (CPU autocast; input normalisation and output
  layers stay float32, `networks.run_mlp`): on this CPU (AMX), with
  float32's subnormals flushed, the update of ppo_sync ran 1.9x and of
  ppo_sync_plus 1.3x as fast (`python -m agile_rl.bench update`, README);
  off until a run shows learning unchanged."""
  hide_gate_after_passage: bool = False
  """Beyond the thesis: from the passage through the ring on, with the drone
  beyond the gate plane, the observation shows the ring hanging still
  (`HideGateAfterPassage`), so the policy hovers at the target instead of
  following the swing. Recorded in policy files: the evaluator flies a policy
  with it as trained (`controller_options`)."""
  compile_networks: bool = False
  """Compile the actor's and the critic's networks with `torch.compile`
  (inductor, in place: state dicts and checkpoints unchanged) for collection,
  GAE and the update. Speed only; the compiled kernels round differently, so
  a run leaves the eager run's float path. The first iterations pay the
  compilation (about a minute on 2 cores; cached across runs). Measured no
  faster here: 0.98-0.99x the update's samples/s (README, Performance)."""
  distribution: str = "tanh_normal"
  """"tanh_normal" keeps actions in [-1, 1] with exact log-probabilities;
  "normal" is rl-games' Gaussian whose samples the controller clips."""
  initial_log_std: float = -0.5
  """Initial log standard deviation of the actions (std 0.61 of a [-1, 1] range)."""
  action_std_min: float = 0.0
  """Beyond the thesis: a floor under the actions' standard deviation (the
  Gaussian's, before the tanh; 0: none, the thesis's trainer). The std is a
  learned parameter that falls through a run; it fell fastest during the
  curriculum's stalled levels (seed 1's runs 22a, 25a, 25b, 26b: 0.023-0.028
  at 40 M against 0.038-0.056 in runs that reached the full ranges,
  docs/learning.md, session 27), so the exploration a wider swing needs is
  gone by the time it comes. Below the floor the std's gradient is zero and
  the run follows its path without the floor until the std first reaches it.
  Deterministic evaluation does not depend on it. 0.1 on seed 1 (run 27a):
  94.3 % success on the train ranges and 82.5 % on the test ranges against
  28.5 % and 26.0 % (run 22a, the same path until the floor bound at 12.9 M).
  0.15 on seed 1 (run 62c) passed the levels faster and then lost the
  traversal at the full ranges (21.5 % train). Off here, as in the thesis's
  trainer; `ppo_sync_plus` sets 0.1 with `action_std_min_until_level` 2.0
  (runs 30b, 31b)."""
  action_std_min_until_level: float = 0.0
  """Beyond the thesis: lift the `action_std_min` floor once the start-state
  curriculum's level reaches this (1.0: the train ranges; 2.0: the widening
  to `curriculum_widen_to` done); 0: the floor holds throughout, as it does
  without a floor, without the start-state curriculum, or where the levels
  end below it (a warning says so). The floor carries the exploration
  through the curriculum's levels (run 27a) but keeps the training passages
  noisier than the deterministic ones they are judged by (run 28a: near
  misses of the 0.1 m bonus sphere), so it can end where the ranges stop
  widening and the std fall on from there."""

  # --- PPO ------------------------------------------------------------------
  gamma: float = 0.99
  """Discount (thesis table 3.4): a horizon of ~100 steps, 1.7 s."""
  lmbda: float = 0.95
  """GAE lambda: rl-games' default tau."""
  clip_epsilon: float = 0.2
  """Importance-ratio clip (thesis table 3.4)."""
  entropy_coeff: float = 0.0
  """No entropy bonus (thesis table 3.4)."""
  critic_coeff: float = 1.0
  """Weight of the value loss; actor and critic share no parameters, so it only
  scales the critic's gradient, which clipping bounds anyway."""
  epochs: int = 5
  """Passes over each batch: rl-games' default mini-epochs."""
  minibatch_size: int = 8192
  """Samples per gradient step: 4 steps an epoch of a 32768 batch."""
  lr: float = 1e-3
  """Initial learning rate (thesis table 3.4)."""
  kl_target: float = 0.008
  """rl-games' adaptive schedule: the rate divides by 1.5 when an iteration's
  KL exceeds twice this and multiplies by 1.5 below half of it; 0 keeps it fixed."""
  lr_min: float = 1e-6
  """Floor of the adaptive schedule (rl-games': 1e-6; the ceiling is LR_MAX).
  Beyond the thesis: the curriculum's stalled levels came with rates of
  2e-4 to 1.5e-3, its promoted ones with 1e-3 to 7.6e-3 (docs/learning.md,
  session 23); a higher floor keeps the steps of a stalled level from
  shrinking. 1e-3 on seed 0 (run 24b): the train ranges at 15.5 M where the
  default's path stalled at level 0.8, 58.7 % against 15.6 % (one seed).
  With today's defaults the rate stays wherever one outlying iteration
  left it, since the KL barely follows it inside the band; 1e-3 on seed 1
  (run 63a, whose rate had sat at 6.67e-4): 93.40 % / 87.16 % test
  against 87.40 % / 75.06 % (60a); on seed 0 (64a, at nearly 59a's
  rate) 76.74 % / 75.06 % against 98.48 % / 92.78 %: a changed path, not a
  better rate, so it stays off. From seed 3's test ranges on (run 68b,
  whose rate had sat at 6.67e-4): 61.78 % / 48.34 % against 66.62 % /
  53.68 % (68a)."""
  kl_target_final: float = 0.0
  """Beyond the thesis: the KL target [nats] at the end of the budget; from
  kl_decay_start on it falls geometrically from kl_target to this, so that the
  late updates take smaller steps: with a constant target run 16a's
  evaluations swung between 60 and 86 %, with 0.001 from 0.6 of the budget
  (run 16c) 75-84 %, and its final policy succeeded in 77 % against 66 %
  (docs/learning.md). 0: kl_target throughout."""
  lr_adapt_every: str = "update"
  """When the adaptive schedule acts: "update", once per update, from the
  mean KL of its minibatches, each measured against the collecting policy
  (every run before session 32); or "minibatch", rl-games' default
  (`schedule_type` "legacy", the thesis's trainer): after every minibatch,
  from that minibatch's KL against the policy that last trained on its
  samples (the collecting one in the first epoch; rl-games' update_mu_sigma),
  so that an update whose 20 steps run away is slowed within itself (a
  rate adapted per update falls by 1.5x per update: run 31a's three updates
  of 0.27, 5.5 and 3.3 nats at 5.4 M, after which its policy crashed in 96 %
  of its episodes and then hovered clear of the gate for 9 M steps,
  docs/learning.md). Needs kl_estimate="analytic". `ppo_sync_plus`'s
  default since session 33: with it seeds 0 and 2 came through the first
  levels (runs 32a, 32b: 96.1 % and 85.3 %), with "update" both stalled
  (31a, 33a); the faithful recipes keep "update"."""
  bounds_loss_coeff: float = 0.0
  """Beyond the thesis's set-up as SPEC states it: the weight of rl-games'
  bounds loss, mean over samples of sum over the 4 actions of
  relu(|loc| - action_loc_bound)^2, on the Gaussian's mean (before the tanh
  for "tanh_normal"), added to the PPO loss; 0: off (every run before
  session 33). Why: run 33a's stall (seed 2) is a policy whose means sit
  deep in the tanh's flat region: after an update of 6.1 nats at 5.3 M
  every evaluation crashed for 13 M steps, with the median |loc| at
  1.1-5.2 and its 99th percentile at 4.3-7.4 (the flying policies' 99th
  percentile: 0.3-2.0). There the actions' gradient through the tanh
  vanishes and a float32 action near +-1 no longer tells its pre-tanh
  value, so PPO's ratio is computed at the wrong point (`train/kl_sampled`
  0.4-137 nats at a closed-form KL of 0.005). The penalty pulls the means
  back and is zero (no gradient, the same path) while they stay inside the
  bound. Resumed in the stall with 1.0 (run 33b) it held them at the bound
  but did not end the stall within 6 M steps; from the first update on
  seed 2 (run 35a, with the per-update rate) there was no stall: 96.3 %,
  0.6 % crashed, 88.0 % on the test ranges at 65.5 M; on seed 0 (run 36a)
  98.1 %, 0.1 %, 88.9 %. `ppo_sync_plus` uses 1.0 since session 34; the
  faithful recipes keep 0."""
  action_loc_bound: float = 3.0
  """Where the bounds loss starts, in the Gaussian's units (pre-tanh for
  "tanh_normal": tanh(3) = 0.995 of the command range; rl-games' soft bound
  is 1.1 for its clipped Normal). `train/loc_beyond_bound` logs the share
  of collected (sample, action) means beyond it."""
  kl_estimate: str = "analytic"
  """How the adaptive schedule measures an iteration's KL: "analytic", in
  closed form from the Gaussians' means and scales (rl-games' policy_kl;
  `objectives/kl.py`), or "sampled", torchrl's kl_approx at the collected
  actions, which actions saturated at the tanh's float32 limit inflate by up
  to ~150 nats each (run 17c: the rate fell to its floor of 1e-6 and stayed;
  runs before session 17 used it)."""
  gae_value_passes: int = 1
  """Critic passes for GAE's values: 1, the observations once and only those
  next observations that are not the following step's
  (`objectives/values.py`, session 21: 0.43x GAE's time), or 2, torchrl's
  `GAE` on the observations and on all next ones, as every run before
  session 22. The values agree to float rounding, which is enough for a run
  to leave its former path within a few iterations (run 22a against 21a):
  2 repeats an earlier run step for step."""
  kl_decay_start: float = 0.5
  """Fraction of total_frames at which kl_target starts falling to
  kl_target_final."""
  max_grad_norm: float = 1.0
  """Gradient clipping: guards the first iterations, when advantages are large."""
  clip_grad_separately: bool = False
  """Clip the actor's and the critic's gradients each to max_grad_norm instead
  of both together: the critic's gradient, from values in the hundreds, is
  otherwise most of the joint norm, and its clipping scales the actor's step
  down most in the minibatches whose value errors (bonus events) are largest."""
  normalize_advantage: bool = True
  """Per-minibatch advantage normalisation, as rl-games."""
  normalize_value: bool = False
  """rl-games' normalize_value: the critic predicts values in units of the
  running mean and std of the value targets, and its squared error is
  divided by their variance. Without it the value loss is in reward units
  squared (values in the hundreds), its gradient 50-3300 against the actor's
  ~1, and the last layer needs thousands of Adam steps to reach the returns."""
  normalize_observations: bool = True
  """Running mean/std of the observation (rl-games' normalize_input); positions
  of metres and rates of rad/s would otherwise differ in scale tenfold."""
  observation_scales: str = "running"
  """With normalize_observations: "running" statistics (rl-games) or "fixed"
  physical scales (`networks.FIXED_OBSERVATION_STD`; beyond the thesis, for
  curricula: a run's first levels would otherwise set the statistics)."""

  # --- evaluation, logging, checkpoints -------------------------------------------
  curriculum: str = "none"
  """"none": the thesis's set-up, the full start ranges from the first
  iteration. "gate_angle": `GateAngleCurriculum`, gate start angles within
  ±curriculum_start rad, widened by curriculum_step each time the training
  success rate reaches curriculum_promote_at. "start_state": `StartCurriculum`,
  the gate's angle and the drone's y, z ranges scaled by a level from
  curriculum_start to 1 (beyond the thesis; one worker)."""
  curriculum_start: float = 0.1
  """First level: the gate start-angle bound [rad] ("gate_angle"), or the
  fraction of the ranges ("start_state")."""
  curriculum_step: float = 0.15
  """Increment of the level at each promotion (its units as curriculum_start)."""
  curriculum_ghost_gate: bool = False
  """"start_state" only: at the first level the gate does not collide with
  the drone; solid from the first promotion on."""
  curriculum_ghost_widening: bool = False
  """"start_state" only: the gate does not collide at any level up to the
  full ranges; then it turns solid in a growing share of the simulations,
  curriculum_step more at each promotion."""
  curriculum_widen_to: str = "none"
  """"start_state" only, beyond the thesis: "none" or a wider preset
  ("test"). After the full ranges of `ranges` (level 1), levels 1 to 2 move
  every start range, the drone's x included, from those to this preset's by
  curriculum_step at each promotion. The periodic evaluation stays on
  `ranges`; the larger batch and the last passage opening come at level 1."""
  close_start_share: float = 0.0
  """Beyond the thesis: once the curriculum is at its full ranges (without a
  curriculum: throughout), this share of the training starts, in [0, 1),
  draws the drone's x from the close_start_depth metres of the x range
  nearest the gate instead of the whole range (`StartRanges.
  close_start_share`): the starts that fail most (docs/learning.md, 22b).
  The evaluation's starts stay uniform; the training success rate is that
  of the mixture."""
  close_start_depth: float = 1.0
  """The x span [m] at the gate's end of the x range that close_start_share's
  starts come from."""
  curriculum_ghost_target: bool = False
  """Reward "sync_through" with a ghost gate only: while the gate collides in
  no simulation, r_target is paid at every step, not only after the passage
  (`TargetAfterPassage.gated`): on the gate's axis the way to the target is
  the way through the ring centre, so the target pulls the drone through it
  before the gating makes the passage what the target's stream costs."""
  curriculum_passage_opening: float = 0.0
  """The `GatePassage` opening [m] at the curriculum's last level; from
  passage_opening at the first level it narrows in step with the levels
  (`curriculum.progress`), so a passage off the centre earns less as the
  swings widen, and at 0.1 only one inside the bonus sphere's radius opens
  r_target of "sync_through". 0: passage_opening at every level."""
  curriculum_widening_passage_opening: float = 0.0
  """Beyond the thesis, with curriculum_widen_to: the `GatePassage` opening
  [m] at the widening's end (level 2); from curriculum_passage_opening at
  level 1 it narrows on with `curriculum.widening`, so that the policy aims
  inside the bonus sphere with a margin (the averaged actors' last failures
  cross the plane 0.10-0.14 m from the centre; docs/learning.md,
  session 47).
  0: curriculum_passage_opening through the widening."""
  widened_train_share: float = 0.0
  """Beyond the thesis, with curriculum_widen_to: once the starts have
  widened all the way (the curriculum's last level), this share of the
  simulations, in [0, 1), keeps drawing its starts from `ranges` (the train
  preset), the rest from curriculum_widen_to's. Without it the train ranges
  are a sub-box of the test ranges with 18 % of their volume, so the
  training that follows the widening spends most of its episodes outside
  the ranges the periodic evaluation and the train goal measure (run 51a:
  its best checkpoint, 42.6 M, 98.90 % on the train ranges and 83.58 % on
  the test ranges; the final one 96.98 and 89.86 %). The training success
  rate is that of the mixture. 0: off."""
  late_passage_opening: float = 0.0
  """Beyond the thesis: the `GatePassage` opening [m] over the budget's last
  share, late_passage_opening_last, whatever the curriculum's level: a
  margin inside the evaluation's 0.1 m sphere while the actors that
  average_actor_last averages are trained. As a late fine-tune from a
  level-2 state it raised seed 2's averaged actor from 95.94 to 97.72 %
  and left seed 1's at 99.40 against 99.18 % (docs/learning.md, runs
  48b-49b). 0: off."""
  late_passage_opening_last: float = 0.2
  """The share of the budget (total_frames), at its end, over which
  late_passage_opening applies, in (0, 1]; 0.2: average_actor_last's."""
  curriculum_promote_at: float = 0.7
  """Training success rate (over the last 10 iterations' ended episodes) that promotes."""
  curriculum_judge_from: float = 0.0
  """The ended episodes that judge a level: those whose gate start angle
  |theta0| is at least this fraction of the level's bound (0: all of them;
  0.5: the faster-swinging half). With all of them, the easy swings, which
  make up most of a level, carry a promotion that the new, faster ones
  alone would not earn."""
  curriculum_demote_at: float = 0.0
  """Training success rate under which 10 iterations demote by curriculum_step
  (0: never)."""
  curriculum_patience_frames: int = 0
  """Env steps after which a level promotes even below curriculum_promote_at
  (rounded up to whole collected batches, joined ones counted one by one
  since session 23; 0: never), so that a plateau below the promotion rate
  does not hold a run at one level to the end of its budget."""
  curriculum_min_stay_frames: int = 0
  """Beyond the thesis: env steps for which a level in
  curriculum_min_stay_levels is kept even when its training success reaches
  curriculum_promote_at (rounded up to whole collected batches; at most the
  patience; 0: off). Seed 0 with `--lr-min 1e-3` (run 64a) passed levels
  0.7-1.0 in 4.2 M steps, on 10-update windows that touched 70 % at
  medians of 59-69 %, and its averaged actor made 76.74 % where 59a, 20.6 M
  steps on those levels, made 98.48 %; the four other whole runs of
  today's defaults spent 23-32 M steps on levels 0.7-1.1
  (docs/learning.md, session 64). With 4 M steps on 64a's configuration
  (run 65a): 97.98 % / 95.16 % test; on today's defaults, seed 1 (run
  66a): 95.84 % / 77.14 % test against 87.40 % / 75.06 %; seed 2 (run
  67a): 23.72 % / 21.34 % test against 57a's 99.78 % / 91.40 %, its
  policy settled on flying beside the ring while level 0.8 was held. So
  it stays off."""
  curriculum_min_stay_levels: typing.Tuple[float, ...] = (0.7, 1.1)
  """The levels (lowest, highest, both included) that
  curriculum_min_stay_frames holds, in the curriculum's level units
  ("start_state": fractions of the preset's ranges, 1-2 the widening to
  the test ranges; "gate_angle": the start-angle bound in rad)."""
  curriculum_rollback_below: float = 0.0
  """Beyond the thesis: when a whole judging window (10 updates) of a level
  succeeds at less than this fraction of the level's best window, the
  networks, optimiser and learning rate go back to their state at that best
  (`agile_rl.objectives.rollback`), and the level is practised again from
  there; in [0, 1), 0: never. For a level whose training collapses (run
  36b, seed 1: 38 % of level 0.3's judged episodes succeeded at 4.8 M, then
  88-100 % crashed at 5.77-5.93 M, and its windows averaged 4 % success
  for the rest of the level's patience). The patience keeps counting
  through rollbacks; run 37a (36b with 0.5): one rollback, at 6.06 M, and
  99.78 % success at 53.5 M (docs/learning.md)."""
  curriculum_rollback_min_best: float = 0.2
  """The level's best window success rate from which a rollback can
  trigger, in (0, 1]: below it the level was never passed at a rate worth
  going back to."""
  curriculum_rollback_to: str = "best"
  """What a rollback restores: "best", the state when the level's best
  window was counted, or "promotion", the state at the level's promotion
  (after the update that promoted it; run 38c: the best window's state was
  already falling; run 39b)."""
  eval_every: int = 50
  """Iterations between deterministic evaluations (0: never)."""
  eval_episodes: int = 256
  """Episodes of each evaluation, on the train ranges, one per simulation."""
  eval_video_every: int = 5
  """Render the first evaluation episode to a gif (runs/<run>/videos, and the
  wandb run) every this many evaluations; 0: never. Needs MUJOCO_GL=egl or
  osmesa (about 10 s a clip); skipped with a note when rendering is off."""
  checkpoint_every: int = 50
  """Iterations between checkpoints (also at the end and on Ctrl-C / SIGTERM)."""
  keep_checkpoints: bool = False
  """Also keep every checkpoint written as checkpoints/<frames>.pt in the run's
  folder (about 3 MB each with [128, 128] networks), e.g. to average the late
  policies (recipes/average_policies.py); checkpoint.pt is the latest either way."""
  average_actor_last: float = 0.0
  """Beyond the thesis: the share of the budget (total_frames), at its end,
  over whose updates the actor's weights are averaged (equal weights, after
  every update; `agile_rl.objectives.averaging`), written as the policy
  file averaged.pt beside checkpoint.pt at every checkpoint and scored by
  every evaluation from then on (eval_averaged/*); in [0, 1], 0: off. Late
  checkpoints swing by up to 12 points of success while their mean flies
  near the best of them (docs/learning.md, runs 44a and 44b). Changes
  nothing in training."""
  logger: str = "wandb"
  """"wandb" (offline unless WANDB_MODE says otherwise) or "csv"."""
  run_dir: str = "runs"
  """Where runs write their logs and checkpoints."""
  run_name: str = ""
  """Name of the run; empty: the recipe's name, the reward and the seed."""

  def __post_init__(self):
    from agile_rl.transforms.rewards import (PASSAGE_OPENING, REWARDS, GatePassage,
                                             SyncHeldAfterPassage, TargetAfterPassage,
                                             check_sync_before_passage)
    from agile_rl.envs.initial_state import RANGES
    from agile_rl.objectives.networks import DISTRIBUTIONS, HIDDEN_DTYPES
    def rewards_with(term):  # the reward names whose terms include `term`
      return ', '.join(repr(name) for name, terms in REWARDS.items() if term in terms)
    def check_reward_has(term, option):  # `option` needs a reward with `term`
      if term not in REWARDS[self.reward]:
        raise ValueError(f"{option} needs a reward with {term.__name__}; "
                         f"allowed: {rewards_with(term)} (got reward={self.reward!r})")
    choices = {"reward": tuple(REWARDS), "ranges": tuple(RANGES),
               "distribution": DISTRIBUTIONS, "logger": ("wandb", "csv"),
               "curriculum": ("none", "gate_angle", "start_state"),
               "rate_loop": ("control", "physics"),
               "observation_scales": ("running", "fixed"),
               "hidden_dtype": HIDDEN_DTYPES, "kl_estimate": ("analytic", "sampled"),
               "gae_value_passes": (1, 2), "lr_adapt_every": ("update", "minibatch")}
    for name, allowed in choices.items():
      if getattr(self, name) not in allowed:
        raise ValueError(f"{name}={getattr(self, name)!r}; allowed values: "
                         f"{', '.join(map(repr, allowed))}")
    positive = ("num_envs", "num_workers", "horizon", "total_frames", "epochs",
                "minibatch_size", "eval_episodes", "checkpoint_every",
                "full_ranges_batches")
    for name in positive:
      if int(getattr(self, name)) < 1:
        raise ValueError(f"{name}={getattr(self, name)!r}; allowed values: "
                         "integers >= 1")
    if not 0 <= self.average_actor_last <= 1:
      raise ValueError(f"average_actor_last={self.average_actor_last!r}; "
                       "allowed values: [0, 1] (a share of total_frames; 0: off)")
    if self.eval_every < 0:
      raise ValueError(f"eval_every={self.eval_every!r}; allowed values: "
                       "integers >= 0 (0: never)")
    if self.num_envs % self.num_workers:
      raise ValueError(f"num_envs={self.num_envs} is not divisible by "
                       f"num_workers={self.num_workers}")
    for name in ("curriculum_ghost_gate", "curriculum_ghost_widening"):
      if getattr(self, name) and self.curriculum != "start_state":
        raise ValueError(f"{name}=True needs curriculum='start_state' "
                         f"(got {self.curriculum!r})")
    if self.curriculum_ghost_gate and self.curriculum_ghost_widening:
      raise ValueError("curriculum_ghost_gate=True and curriculum_ghost_widening"
                       "=True exclude each other; allowed: one of them")
    if self.curriculum_widen_to not in ("none", *RANGES):
      raise ValueError(f"curriculum_widen_to={self.curriculum_widen_to!r}; "
                       f"allowed values: 'none', {', '.join(map(repr, RANGES))}")
    if self.curriculum_widen_to != "none":
      if self.curriculum != "start_state":
        raise ValueError(f"curriculum_widen_to={self.curriculum_widen_to!r} "
                         f"needs curriculum='start_state' (got {self.curriculum!r})")
      if self.curriculum_ghost_widening:
        raise ValueError("curriculum_widen_to and curriculum_ghost_widening=True "
                         "exclude each other (both use levels 1 to 2); "
                         "allowed: one of them")
    if self.full_ranges_batches_after_frames < 0:
      raise ValueError(f"full_ranges_batches_after_frames="
                       f"{self.full_ranges_batches_after_frames!r}; allowed "
                       "values: integers >= 0 (env steps; 0: never)")
    if self.full_ranges_batches_after_frames and self.curriculum == "none":
      raise ValueError(f"full_ranges_batches_after_frames="
                       f"{self.full_ranges_batches_after_frames!r} needs a "
                       "curriculum; allowed: 0 with curriculum='none'")
    if self.full_ranges_batches_after_frames and self.full_ranges_batches == 1:
      raise ValueError(f"full_ranges_batches_after_frames="
                       f"{self.full_ranges_batches_after_frames!r} joins "
                       "full_ranges_batches batches, which is 1; allowed: 0, or "
                       "full_ranges_batches >= 2")
    if not 0 <= self.full_ranges_batches_from <= 1:
      raise ValueError(f"full_ranges_batches_from={self.full_ranges_batches_from!r}; "
                       "allowed values: [0, 1]")
    if not self.full_ranges_batches_from <= self.full_ranges_batches_until <= 1:
      raise ValueError(f"full_ranges_batches_until={self.full_ranges_batches_until!r}; "
                       "allowed values: [full_ranges_batches_from "
                       f"({self.full_ranges_batches_from!r}), 1]")
    # StartRanges checks the share and the depth, before anything runs
    dataclasses.replace(RANGES[self.ranges], close_start_share=self.close_start_share,
                        close_start_depth=self.close_start_depth)
    if self.close_start_share and self.num_workers != 1:
      raise ValueError(f"close_start_share={self.close_start_share!r} needs "
                       f"num_workers=1 (got {self.num_workers})")
    if self.curriculum_ghost_target:
      if not (self.curriculum_ghost_gate or self.curriculum_ghost_widening):
        raise ValueError("curriculum_ghost_target=True needs a ghost gate: "
                         "curriculum_ghost_gate=True or "
                         "curriculum_ghost_widening=True")
      check_reward_has(TargetAfterPassage, "curriculum_ghost_target=True")
    if not 0 <= self.curriculum_demote_at < self.curriculum_promote_at:
      raise ValueError(f"curriculum_demote_at={self.curriculum_demote_at!r}; "
                       f"allowed values: [0, curriculum_promote_at="
                       f"{self.curriculum_promote_at!r})")
    if not 0 <= self.curriculum_judge_from < 1:
      raise ValueError(f"curriculum_judge_from={self.curriculum_judge_from!r}; "
                       "allowed values: [0, 1)")
    if self.curriculum_judge_from and self.curriculum == "none":
      raise ValueError(f"curriculum_judge_from={self.curriculum_judge_from!r} "
                       "needs a curriculum; allowed: 0 with curriculum='none'")
    if self.curriculum_patience_frames < 0:
      raise ValueError(f"curriculum_patience_frames="
                       f"{self.curriculum_patience_frames!r}; allowed values: "
                       f">= 0 (0: never)")
    if not 0 <= self.curriculum_min_stay_frames <= (
        self.curriculum_patience_frames or float("inf")):
      raise ValueError(f"curriculum_min_stay_frames="
                       f"{self.curriculum_min_stay_frames!r}; allowed values: "
                       f"[0, curriculum_patience_frames="
                       f"{self.curriculum_patience_frames!r}] (0: off; "
                       f"any >= 0 without a patience)")
    if self.curriculum_min_stay_frames and self.curriculum == "none":
      raise ValueError(f"curriculum_min_stay_frames="
                       f"{self.curriculum_min_stay_frames!r} needs a curriculum; "
                       "allowed: 0 with curriculum='none'")
    if (len(self.curriculum_min_stay_levels) != 2
        or self.curriculum_min_stay_levels[0] > self.curriculum_min_stay_levels[1]):
      raise ValueError(f"curriculum_min_stay_levels="
                       f"{tuple(self.curriculum_min_stay_levels)!r}; allowed "
                       "values: two levels (lowest, highest), lowest <= highest")
    if not 0 <= self.curriculum_rollback_below < 1:
      raise ValueError(f"curriculum_rollback_below={self.curriculum_rollback_below!r}; "
                       "allowed values: [0, 1) (0: never)")
    if not 0 < self.curriculum_rollback_min_best <= 1:
      raise ValueError(f"curriculum_rollback_min_best="
                       f"{self.curriculum_rollback_min_best!r}; allowed values: (0, 1]")
    if self.curriculum_rollback_to not in LevelRollback.KEEP:
      raise ValueError(f"curriculum_rollback_to={self.curriculum_rollback_to!r}; "
                       f"allowed values: {', '.join(LevelRollback.KEEP)}")
    if self.curriculum_rollback_below and self.curriculum == "none":
      raise ValueError(f"curriculum_rollback_below={self.curriculum_rollback_below!r} "
                       "needs a curriculum; allowed: 0 with curriculum='none'")
    if self.curriculum != "none" and self.num_workers != 1:
      raise ValueError(f"curriculum={self.curriculum!r} needs num_workers=1 "
                       f"(got {self.num_workers})")
    if self.frames_per_batch % self.minibatch_size:
      raise ValueError(
          f"minibatch_size={self.minibatch_size} does not divide the batch of "
          f"num_envs x horizon = {self.frames_per_batch} samples")
    if not self.gate_bonus >= 0:
      raise ValueError(f"gate_bonus={self.gate_bonus!r}; allowed values: >= 0")
    if not 0 < self.passage_opening <= PASSAGE_OPENING + 1e-9:
      raise ValueError(f"passage_opening={self.passage_opening!r}; allowed "
                       "values: (0, 0.205] m")
    if self.curriculum_passage_opening:
      if not 0 < self.curriculum_passage_opening <= self.passage_opening:
        raise ValueError(
            f"curriculum_passage_opening={self.curriculum_passage_opening!r}; "
            f"allowed values: 0 (off) or (0, passage_opening="
            f"{self.passage_opening!r}] m")
      if self.curriculum == "none":
        raise ValueError("curriculum_passage_opening needs a curriculum "
                         "(got curriculum='none')")
      check_reward_has(GatePassage, "curriculum_passage_opening")
    widened = self.curriculum_widening_passage_opening
    if widened:
      if not 0 < widened <= (self.curriculum_passage_opening or 0):
        raise ValueError(
            f"curriculum_widening_passage_opening={widened!r}; allowed values: "
            f"0 (off) or (0, curriculum_passage_opening="
            f"{self.curriculum_passage_opening!r}] m (which must be set)")
      if self.curriculum_widen_to == "none":
        raise ValueError("curriculum_widening_passage_opening needs a widening "
                         "(got curriculum_widen_to='none')")
    if self.widened_train_share:
      if not 0 < self.widened_train_share < 1:
        raise ValueError(f"widened_train_share={self.widened_train_share!r}; "
                         "allowed values: [0, 1) (0: off)")
      if self.curriculum_widen_to == "none":
        raise ValueError(f"widened_train_share={self.widened_train_share!r} "
                         "needs a widening (got curriculum_widen_to='none')")
    if self.late_passage_opening:
      if not self.late_passage_opening > 0:
        raise ValueError(f"late_passage_opening={self.late_passage_opening!r}; "
                         "allowed values: 0 (off) or > 0 m")
      if not 0 < self.late_passage_opening_last <= 1:
        raise ValueError(f"late_passage_opening_last={self.late_passage_opening_last!r}; "
                         "allowed values: (0, 1]")
      check_reward_has(GatePassage, "late_passage_opening")
    if self.passage_full_speed:
      if not self.passage_full_speed > 0:
        raise ValueError(f"passage_full_speed={self.passage_full_speed!r}; "
                         "allowed values: 0 (off) or > 0 m/s")
      check_reward_has(GatePassage, "passage_full_speed")
    if self.passage_max_speed:
      if not self.passage_max_speed > 0:
        raise ValueError(f"passage_max_speed={self.passage_max_speed!r}; "
                         "allowed values: 0 (off) or > 0 m/s")
      if not self.passage_max_speed >= self.passage_full_speed:
        raise ValueError(f"passage_max_speed={self.passage_max_speed!r}; allowed "
                         "values: 0 (off) or >= passage_full_speed "
                         f"({self.passage_full_speed!r}) m/s")
      check_reward_has(GatePassage, "passage_max_speed")
    check_sync_before_passage(self.sync_before_passage)
    if self.sync_before_passage != 1.0:
      check_reward_has(SyncHeldAfterPassage,
                       f"sync_before_passage={self.sync_before_passage!r}")
    if not self.yaw_rate_max >= 0:
      raise ValueError(f"yaw_rate_max={self.yaw_rate_max!r}; allowed values: "
                       ">= 0 rad/s (0 holds the heading)")
    if len(self.rate_d_gains) != 3 or min(self.rate_d_gains) < 0:
      raise ValueError(f"rate_d_gains={tuple(self.rate_d_gains)!r}; allowed "
                       "values: three gains >= 0 (roll, pitch, yaw)")
    if not (self.kl_target_final == 0 or 0 < self.kl_target_final <= self.kl_target):
      raise ValueError(f"kl_target_final={self.kl_target_final!r}; allowed "
                       f"values: 0 (off) or (0, kl_target={self.kl_target!r}]")
    if not 0 <= self.kl_decay_start < 1:
      raise ValueError(f"kl_decay_start={self.kl_decay_start!r}; allowed "
                       "values: [0, 1), a fraction of total_frames")
    for name in ("lr", "gamma", "lmbda", "clip_epsilon"):
      if not 0 < getattr(self, name) <= 1:
        raise ValueError(f"{name}={getattr(self, name)!r}; allowed values: (0, 1]")
    if not self.bounds_loss_coeff >= 0:
      raise ValueError(f"bounds_loss_coeff={self.bounds_loss_coeff!r}; allowed "
                       "values: >= 0 (0: no bounds loss)")
    if not self.action_loc_bound > 0:
      raise ValueError(f"action_loc_bound={self.action_loc_bound!r}; allowed "
                       "values: > 0, in the Gaussian's units (pre-tanh)")
    if not 0 <= self.action_std_min < 1:
      raise ValueError(f"action_std_min={self.action_std_min!r}; allowed values: "
                       "[0, 1) (0: no floor)")
    until = self.action_std_min_until_level
    if not 0 <= until <= 2.0:
      raise ValueError(f"action_std_min_until_level={until!r}; allowed values: "
                       "0 (never lifted) or a curriculum level in (0, 2]")
    if until and self.action_std_min:
      # StartCurriculum.final: its levels go on to 2 only with a second phase
      last = (0.0 if self.curriculum != "start_state" else
              2.0 if self.curriculum_widen_to != "none" or self.curriculum_ghost_widening
              else 1.0)
      if last and not self.curriculum_start < until:
        raise ValueError(
            f"action_std_min_until_level={until!r}; allowed values: 0 (never "
            f"lifted) or above curriculum_start={self.curriculum_start!r}")
      if until > last:
        # ppo_sync_plus's default (2.0) beside --curriculum-widen-to none or
        # --curriculum none: a warning, so that one flag does not need another
        why = (f"the curriculum's levels end at {last:g}" if last else
               f"curriculum={self.curriculum!r} has no levels")
        warnings.warn(f"action_std_min_until_level={until!r} is never reached ({why}): "
                      f"the floor action_std_min={self.action_std_min!r} holds throughout",
                      stacklevel=3)
    if self.lr_adapt_every == "minibatch" and self.kl_estimate != "analytic":
      raise ValueError(f"lr_adapt_every='minibatch' needs kl_estimate='analytic' "
                       f"(got {self.kl_estimate!r}): the KL against the policy that "
                       f"last trained on a sample is the Gaussians' closed form")
    if not 0 < self.lr_min <= min(self.lr, LR_MAX):
      raise ValueError(f"lr_min={self.lr_min!r}; allowed values: "
                       f"(0, min(lr={self.lr!r}, {LR_MAX:g})]")

  @property
  def frames_per_batch(self):
    return self.num_envs * self.horizon

  def action_std_min_at(self, level):
    """The floor under the actions' std (pre-tanh action units) at the
    curriculum's `level`: action_std_min, and 0 from
    action_std_min_until_level on (if set). The first level is below it
    (validated), so the head is built with action_std_min."""
    until = self.action_std_min_until_level
    if until and level >= until - 1e-9:  # levels are sums of 0.1 steps
      return 0.0
    return self.action_std_min

  def passage_opening_at(self, progress, widening=0.0):
    """The `GatePassage` opening [m] at the curriculum's `progress` (0 at the
    first level, 1 at the preset's full ranges) and `widening` (0 to 1 over
    levels 1 to 2): passage_opening narrowing linearly to
    curriculum_passage_opening, then to curriculum_widening_passage_opening
    (each only if set)."""
    opening = self.passage_opening
    if self.curriculum_passage_opening:
      opening += progress * (self.curriculum_passage_opening - self.passage_opening)
      if self.curriculum_widening_passage_opening:
        opening += widening * (self.curriculum_widening_passage_opening
                               - self.curriculum_passage_opening)
    return opening

  def kl_target_at(self, frames):
    """The adaptive schedule's KL target after `frames` env steps: kl_target,
    then from kl_decay_start * total_frames a geometric fall to
    kl_target_final at total_frames (constant when that is 0)."""
    if self.kl_target_final <= 0:
      return self.kl_target
    start = self.kl_decay_start * self.total_frames
    progress = min(max((frames - start) / (self.total_frames - start), 0.0), 1.0)
    return self.kl_target * (self.kl_target_final / self.kl_target) ** progress

  def adapted_lr(self, lr, kl, frames):
    """rl-games' adaptive rule: the learning rate after a measured `kl`
    [nats] at `frames` env steps, divided by 1.5 above twice the target,
    multiplied by 1.5 below half of it, within [lr_min, LR_MAX]; unchanged
    when the target is 0 (a fixed rate)."""
    kl_target = self.kl_target_at(frames)
    if kl_target <= 0:
      return lr
    if kl > 2 * kl_target:
      lr = lr / 1.5
    elif kl < kl_target / 2:
      lr = min(lr * 1.5, LR_MAX)
    return max(lr, self.lr_min)  # also a floor raised on --resume

  def late_passage_opening_at(self, frames):
    """The `GatePassage` opening [m] that late_passage_opening sets for the
    batches collected after `frames` env steps, or None before its share of
    the budget (and when it is off)."""
    if (self.late_passage_opening
        and frames >= (1 - self.late_passage_opening_last) * self.total_frames):
      return self.late_passage_opening
    return None

  def averages_actor_at(self, frames):
    """Whether the update after `frames` env steps is one of those that
    average_actor_last averages: of the budget's last share."""
    return (self.average_actor_last > 0
            and frames > (1 - self.average_actor_last) * self.total_frames)

  def to_dict(self):
    return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def with_current_names(values):
  """A checkpoint's config dict under today's option names. Session 20's
  first name for full_ranges_batches was full_ranges_horizon, in control
  steps per update (64 = 2 batches of 32); runs 20b and 20c carry it."""
  values = dict(values)
  if "full_ranges_horizon" in values:
    steps = values.pop("full_ranges_horizon")
    horizon = values.get("horizon", PPOConfig.horizon)
    values["full_ranges_batches"] = max(steps // horizon, 1)
  return values
