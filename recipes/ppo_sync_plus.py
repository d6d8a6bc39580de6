"""PPO with the sync reward and what goes beyond the thesis to make traversal learn.

    python recipes/ppo_sync_plus.py [--help]

The same loop and evaluation as recipes/ppo_sync.py (the faithful recipe),
with these changes, each measured in docs/learning.md (runs 2b-6b):

- reward "sync_through": the sync reward plus `GateProgress`, 10 per metre of
  approach to the ring centre until the gate bonus is paid (a potential, so
  flying around the gate earns nothing that flying through it does not), and
  `GatePassage`, up to 100 once for crossing the gate plane inside the ring,
  more the nearer the centre ("sync_passage", runs 3c-6a); and r_target paid
  only once the drone has passed through the ring (`TargetAfterPassage`), so
  that hovering at the target after flying around the gate is no longer a
  stream worth more than the attempts (run 6b: the first run whose curriculum
  reached the full ranges, best evaluation 48 % against 4b's 23 %);
- the sync terms held at their maximum once the drone is through the ring
  (reward "sync_through_held"; the thesis's own suggestion against its
  policy's oscillation at the target): the sync terms no longer pull the
  drone after the swinging ring while it hovers at the target, and a passage
  is worth what it was. Three seeds, none against: seed 2 87.1 % (best,
  run 15b) against 77.7 % (run 13b+), seed 0 34.9 % at 40 M (run 17a)
  against 32.3 % (run 12c; best 46.0 %), seed 1 level (run 16b against 15a);
  "sync_through" was the default until session 17;
- the passage narrowed with the curriculum (`--curriculum-passage-opening
  0.1`): `GatePassage`'s opening shrinks from 0.205 m at the first level to
  the bonus sphere's 0.1 m at the full ranges, so passing the ring off its
  centre earns less as the swings widen and, at the full ranges, opens
  r_target only inside the 0.1 m the thesis's traversal asks for (run 7a:
  81 % success on the train ranges against 6b's 43 %; the same opening from
  the first level, run 5d, never left it);
- a margin inside the bonus sphere over the budget's last fifth
  (`--late-passage-opening 0.08`): `GatePassage` pays passages within
  0.08 m of the ring centre from 52.4 M env steps on, whatever the level,
  over the steps whose actors averaged.pt averages; each seed against its
  control from the same state (the averaged actor, train ranges, 5000
  episodes): seed 2 97.72 % against 95.94 % (runs 48c, 48b), seed 1 99.40
  against 99.18 % (49b, 49a), seed 0 81.16 against 78.14 % (49d, 49e), no
  loss on the test ranges (since session 50);
- the rate loop as fast as the thesis's (`--rate-d-gains 0 0 0`): time
  constants 0.04 s roll and pitch instead of SPEC's D = 1's 0.08 s; its
  policies fly with this controller (`agile_rl.controller_options`);
- a curriculum over the start states (`--curriculum start_state`,
  agile_rl/objectives/curriculum.py): training starts with the gate hanging
  still and the drone on the gate's axis; each time 40 % of the training
  episodes (stochastic actions) succeed, the gate's start angle and the
  drone's y and z ranges widen by a tenth of the preset's, up to the full
  ranges. At the first level the gate does not collide (a "ghost gate",
  `--curriculum-ghost-gate`), so the flight through the ring is learned before
  a wobbly policy learns that the ring's surroundings end episodes. The
  periodic evaluation always uses the full ranges and a solid gate. While the
  gate is a ghost, r_target is paid at every step (`--curriculum-ghost-target`):
  on the gate's axis the target pulls the drone through the ring centre; with
  it gated, seed 2's drone stopped 0.88 m before the ring at the first level
  (run 9a: 0 % training success there; the patience then moved a policy that
  had never flown through into the solid gate: 0.08 % at the end; with the
  ghost target, run 9c, level 0 promoted at 1.0 M and the best evaluation
  reached 48.7 %; seeds 0 and 1 were measured without it). A level is kept
  for at most 8 M env steps (`--curriculum-patience-frames`): with seed 1
  the 40 % was not reached at level 0.8 for the last 40 M steps (run 7b,
  27.9 % success), with the patience the full ranges came at 34.9 M
  (run 8a, 43.4 %; seed 0, run 7a, was measured without it: one of its
  promotions would have come 2.3 M steps sooner);
- a level judged by its faster swings (`--curriculum-judge-from 0.5`): only
  the ended episodes whose gate start angle |theta0| is at least half the
  level's bound count towards its 40 %, so the slow swings of the levels
  before, most of a level's episodes, no longer carry a promotion that the
  new ones would not earn. Seed 0: 83.7 % at 40 M (run 18b) against 34.9 %
  (run 17a) and 23.0 % (run 18a, the closed-form KL); seed 1: 61.8 % at 40 M
  (run 18c) against 34.0 % (run 16b): two seeds of two for it;
- twice the batch at the full ranges (`--full-ranges-batches 2`): once the
  curriculum has widened to the full ranges, each update trains on two
  consecutive collected batches, 65536 samples (the thesis's 4096 x 16),
  in minibatches of 16384. Seed 0 from scratch: 95.0 % success, 0.2 %
  crashed at 39.3 M (run 20c, 45.5 min; 63.9 % on the test ranges) against
  83.7 % and 3.9 % with the batch of the levels throughout (run 18b, 40 M).
  Resumed from a 40 M checkpoint to 65.5 M it ended at 89.0 % (seed 0,
  runs 19d-20a) and 89.2 % (seed 2, run 20b) where the recipe's batch fell
  to 69.4 % and 76.8 % (runs 19b, 16c);
- the starts widened on to the test ranges after the train ranges
  (`--curriculum-widen-to test`): once the curriculum is at the train
  ranges, ten more levels move every start range, the drone's x included,
  to the test preset's, promoted by the same rule. Seed 0: 73.3 % success on
  the test ranges (the thesis: 77.3 %) against 63.9 % without (run 21d
  against 20c, the same steps to the train ranges at 13.5 M), 93.6 % with
  0.3 % crashed on the train ranges against 95.0 % and 0.2 %; trained on
  the test ranges from the start instead, the fast swings are not learned
  (runs 19c, 21b: 60.2 % there). The periodic evaluation stays on the train
  ranges;
- a floor of 0.1 under the actions' standard deviation until the widening
  to the test ranges is done (`--action-std-min 0.1
  --action-std-min-until-level 2.0`): the std is learned and fell to
  0.023-0.028 in seed 1's stalled runs, so the exploration a wider swing
  needs was gone when it came; with the floor the same path reached the
  train ranges (run 27a: 94.3 % at 40 M against 28.5 %, run 22a, the same
  run until the floor bound at 12.9 M). Held to the end it keeps the
  training passages noisier than the deterministic ones (run 28a, seed 0:
  89.1 %, near misses of the bonus sphere); lifted once the ranges stop
  widening the std falls on (run 30a: 92.5 % at 40 M, 28a's run until the
  lift);
- the thesis's 65.5 M env steps (`--total-frames 65536000`, 2000
  iterations): without the floor five runs went on from a 40 M checkpoint
  to 65.5 M and all five ended below their start (runs 16a, 16c, 17b, 17d,
  19b), with the aim at the ring drifting off its centre, and the budget
  was 40.0 M from session 19 to 30; with the floor lifted the last 25 M
  paid on both seeds: seed 1 went from 94.3 % to 99.9 % with nothing
  crashed on the train ranges and 93.3 % on the test ranges (run 30b; 27a's
  run to 40 M), seed 0 from 92.5 % to 95.9 % with 0.2 % crashed and 89.7 %
  on the test ranges (run 31b; 30a's run to 40 M). A curriculum that stalls
  in its first levels is helped by neither (run 31a, seed 0 with GAE's one
  critic pass on session 31's machine: level 0.6 at 41 M, 9.4 %);
- rl-games' per-minibatch learning-rate schedule (`--lr-adapt-every
  minibatch`, its default "legacy" schedule): the KL-adaptive rate acts
  after every minibatch instead of once per update. With the per-update
  rate both seeds it was paired on stalled in the first levels after an
  update of 5.5-6.1 nats (seed 0, run 31a: 9.4 % at 41 M; seed 2, run 33a:
  every episode crashed from 5.4 M, stopped at 18.6 M); with it seed 0
  reached 96.1 % with 0.1 % crashed and 90.2 % on the test ranges (run
  32a) and seed 2 85.3 % and 71.5 % (run 32b). It was the default in
  session 33 only (`--lr-adapt-every minibatch`);
- rl-games' bounds loss (`--bounds-loss-coeff 1.0`, `--action-loc-bound
  3`): relu(|loc| - 3)^2 on the Gaussian's pre-tanh mean, zero inside the
  bound. 33a's stalled policy had its means deep in the tanh's flat
  region (99th percentile |loc| 4.3-7.4), where the sampled ratio is taken
  at the wrong point. With it and the per-update rate neither seed stalled:
  seed 2 96.3 % with 0.6 % crashed and 88.0 % on the test ranges (run 35a,
  33a's path to 1.67 M), seed 0 98.1 %, 0.1 % and 88.9 % (run 36a; another
  machine than 31a's, whose path it left at the first update, so on seed 0
  the loss's part is not separated from the draw). Against the
  per-minibatch rate without it (32a, 32b): +2.0 and +11.0 points on the
  train ranges, -1.3 and +16.5 on the test ranges;
- fixed observation scales (`--observation-scales fixed`): the running
  statistics of a curriculum run are those of its still-gate start, and clip
  the gate's speed later; with fixed ones every level came three times sooner;
- actor and critic gradients clipped separately (`--clip-grad-separately`):
  jointly, the critic's gradient (values in the hundreds) scales the actor's
  step down by 50-3000 times;
- a privileged critic (`--privileged-critic`) that also sees whether the
  bonus is paid and the gate's angle and rate; the actor sees the 19-number
  observation only, so the policy is deployed like the faithful one's;
- value normalisation (`--normalize-value`, rl-games' normalize_value): the
  critic predicts in units of the value targets' running statistics (run 4b:
  the first run past level 0.3, best evaluation 23 % against 3d's 13 %);
- [128, 128] networks: twice the steps per second of the thesis's
  [256, 256, 128] here, and enough for the hover (SPEC section 9);
- networks symmetric under the task's y -> -y mirror (`--mirror-symmetric`,
  `agile_rl/objectives/symmetry.py`): an equivariant actor and an invariant
  critic, each the average over a state and its mirror image. Without it
  the still ring is crossed ~0.1 m to one side of its centre (run 11); with
  it, two of three seeds did better at equal settings (seed 2: 77.7 % at
  36 M, run 13b, against 9c's 30.7 % / 48.7 % best; seed 0: 32.3 % at 40 M
  under a fixed level schedule, run 12c, against 10.4 %), seed 1 worse
  (run 12b against 11a under the fixed schedule; 35.1 % with these defaults,
  run 15a, against 8a's 43.4 % without the ghost target); ~1.3x the wall
  time (76.5 min for the budget, run 15a).

Not yet a default: a rollback to a curriculum level's best policy when its
training collapses (`--curriculum-rollback-below 0.5`,
agile_rl/objectives/rollback.py): seed 1's run 36b, whose level 0.3
collapsed at 5.5-5.9 M and whose every later level held the patience
(41.9 %), reached 99.8 % with nothing crashed and 91.3 % on the test ranges
with it at 53.5 M (run 37a, the same float path until it fired, once, at
6.06 M; 96.6 % / 90.4 % test at the budget's end); one seed so far.
Replayed on the other runs' logs (recipes/replay_rollback.py) it would not
have fired on seed 0 (36a) and would have on seed 2 (35a, 15.2 M); on a
new draw of seed 2 (run 38b, with --curriculum-rollback-min-best 0.15) it
went back six times at level 0.4 and each kept policy fell again (91.0 % /
79.4 % test): the kept best window's policy was already falling (run 38c).
Going back to the level's promotion instead (`--curriculum-rollback-to
promotion`, run 39b) held level 0.4 but passed the later levels slowly (8 %
at 24.6 M against 38b's 70 %; stopped at 26.2 M).

`GatePassage`, the separate clipping and the privileged critic came in one
run (3c), fixed scales in the next (3d), value normalisation in 4b, the fast
rate loop in 6a, the gated target term in 6b, the narrowing passage in 7a,
the patience in 8a, the ghost target in 9c, the mirror in 12b-15a (the
default since session 15), the held sync terms in 15b-17a (since session
17), the faster-half judging in 18b-18c (since session 18), the 40 M
budget after 19b (sessions 19-30), the larger batch at the full ranges
after 20c (since session 20), the widening to the test ranges after 21d
(since session 21), the lifted floor and the 65.5 M budget after 30b and
31b (since session 31), the per-minibatch rate after 32a and 32b-33a
(session 33), the bounds loss with the per-update rate after 35a and 36a
(since session 34), the late margin after 48b-49e (since session 50);
the first three are not ablated one by
one, and the last five were measured with the fast loop only.

The recipe also writes averaged.pt, the mean actor of the budget's last
fifth of updates (`--average-actor-last 0.2`, since session 45; it changes
nothing in training): late checkpoints of one run swing by up to 12 points
of success while the mean of their weights flies near the best of them
(run 44a: final checkpoint 85.4 %, the mean of its last 13 M steps' kept
checkpoints 93.5 %, run 44b).
"""

from ppo import main

# The recipe's settings (its flags' defaults); recipes/replay_rollback.py reads them.
DEFAULTS = dict(
    reward="sync_through_held", rate_d_gains=(0.0, 0.0, 0.0),
    curriculum="start_state", curriculum_passage_opening=0.1,
    curriculum_start=0.0, curriculum_step=0.1, curriculum_promote_at=0.4,
    curriculum_patience_frames=8_000_000, curriculum_judge_from=0.5,
    curriculum_ghost_gate=True, curriculum_ghost_target=True,
    observation_scales="fixed",
    clip_grad_separately=True, privileged_critic=True, normalize_value=True,
    actor_hidden=(128, 128), critic_hidden=(128, 128), mirror_symmetric=True,
    full_ranges_batches=2, curriculum_widen_to="test",
    action_std_min=0.1, action_std_min_until_level=2.0, total_frames=65_536_000,
    lr_adapt_every="update", bounds_loss_coeff=1.0, average_actor_last=0.2,
    late_passage_opening=0.08)

if __name__ == "__main__":
  main("ppo_sync_plus", **DEFAULTS)
