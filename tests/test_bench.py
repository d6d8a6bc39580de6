"""The benchmark suite runs from its command line and prints its JSON (tiny sizes:
the figures themselves are measured by running it, never asserted in tests)."""

import json
import os
import subprocess
import sys

import pytest

TINY = {
    "env": ["--num-envs", "16", "--nthread", "1", "--workers", "2", "--rounds", "1",
            "--seconds", "0.2"],
    "scaling": ["--num-envs", "8", "32", "--nthread", "1", "2", "--workers", "1",
                "--rounds", "1", "--seconds", "0.2"],
    "collect": ["--num-envs", "16", "--horizon", "4", "--nthread", "1",
                "--torch-threads", "1", "--rounds", "2", "--batches", "1"],
    "update": ["--num-envs", "16", "--horizon", "8", "--minibatch-size", "64",
               "--iterations", "2", "--rounds", "1", "--variants", "ppo_sync",
               "ppo_sync_bf16", "ppo_sync_plus", "ppo_sync_plus_bf16"],  # compiling: test_ppo
    "train": ["--num-envs", "16", "--minibatch-size", "64", "--frames", "1024",
              "--eval-every", "1", "--eval-episodes", "8"],
}
FIGURES = {
    "env": ["a_parallel_composer_steps_per_s", "b_batched_steps_per_s",
            "c_raw_batch_steps_per_s", "d_make_env_sync_steps_per_s"],
    "scaling": ["worst_growth_per_doubling", "batched_over_naive_best"],
    "collect": ["random_steps_per_s", "thesis_steps_per_s", "small_steps_per_s"],
    "update": ["ppo_sync_update_samples_per_s", "ppo_sync_plus_update_samples_per_s",
               "ppo_sync_update_share", "ppo_sync_plus_update_share",
               "ppo_sync_bf16_update_samples_per_s", "ppo_sync_bf16_over_float32",
               "ppo_sync_plus_bf16_over_float32"],
    "train": ["frames_budget"],
}


@pytest.mark.parametrize("name", sorted(TINY))
def test_benchmark_prints_its_json(name):
  env = dict(os.environ, MUJOCO_GL="disable")
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", name, *TINY[name]],
                       env=env, capture_output=True, text=True, timeout=600)
  assert out.returncode == 0, out.stderr[-2000:]
  result = json.loads(out.stdout)
  assert result["benchmark"] == name
  for key in FIGURES[name]:
    assert result[key] > 0, key
  if name == "scaling":  # every kind at every size and thread count, measured
    rows = {(row["kind"], row["num_envs"], row["nthread"]): row for row in result["table"]}
    assert set(rows) == {(kind, n, t) for kind in ("batched", "make_env", "raw")
                         for n in (8, 32) for t in (1, 2)}
    assert all(row["steps_per_s"] > 0 and row["ms_per_step"] > 0 for row in rows.values())
    assert len(result["time_per_step_growth_per_doubling"]) == 3 * 2
    assert result["naive_parallel_composer_steps_per_s"]["1"] > 0
  if name == "train":  # a random start reaches no threshold in 1024 steps
    for configuration in ("thesis", "default"):
      run = result[configuration]
      assert run["frames"] >= 1024 and run["evaluations"] >= 1
      assert run["frames_to_90"] is None and run["seconds_to_90"] is None
      assert 0 <= run["best_success"] <= 1


def test_the_suite_lists_its_benchmarks():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "--help"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 0, out.stderr[-2000:]  # the summaries' "%" once broke it
  for name in ("env", "scaling", "collect", "update", "train", "all"):
    assert f"    {name} " in out.stdout, name


def test_unknown_benchmark_is_refused():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "fast"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 2
  assert "invalid choice: 'fast'" in out.stderr and "'collect'" in out.stderr


@pytest.mark.parametrize("flags, message", [
    (["--num-envs", "1024", "256"], "--num-envs 1024 256: allowed values: distinct numbers"),
    (["--nthread", "0"], "--nthread 0: allowed values: integers >= 1"),
])
def test_scaling_benchmark_refuses_bad_sizes_before_building(flags, message):
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "scaling", *flags],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 1
  assert message in out.stderr


def test_update_benchmark_refuses_an_unknown_variant():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "update",
                        "--variants", "ppo_sync", "ppo_fast"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 1
  assert "--variants ppo_fast: allowed values: ppo_sync, ppo_sync_bf16" in out.stderr
