# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 500 --level 10 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: pursuit_evasion
actors: MPC evaders (shared) with teammate-separation and geofence constraints
level: 10
world_steps: 34.54M + 11.99M
quoted:
  evader_win_rate: 0.866
quoted_episodes: 500
quoted_seed: 1
card: docs/policies/pe_mpc_safe_256x2.md
