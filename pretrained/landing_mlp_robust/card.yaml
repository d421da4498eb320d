# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 200 --level 6 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: landing
actors: MLP drone + MLP rover, 2-step action history, state estimator
level: 6
world_steps: 41.48M + 14.75M
quoted:
  landing_rate: 0.72
  landing_rate_transfer: 0.545
quoted_episodes: 200
quoted_seed: 1
card: docs/policies/landing_mlp_robust.md
