# Constraint-aware MA-AC-MPC evaders (not a paper preset): the published MPC preset plus
# the evaders' soft state constraints (actor.mpc_constraints: safe,
# marlmpc.envs.pursuit_evasion.constraints): per MPC stage a braking-distance barrier
# towards the teammate, predicted at constant velocity, and six towards the geofence's
# faces, with their parameters read off each evader's observation. Fine-tuned at level 10
# from the shipped level-10 policy (pretrained/pe_mpc_safe_256x2 started from the earlier,
# summed-bonus level-10 run pe_mpc_s0, which is not shipped; its checkpoint is in git
# history at commit d3dde2f, docs/results/pursuit_evasion/runs/pe_mpc_s0); from scratch set
# init_from: null and level: 1. Results: docs/results/constraints.md.
env: pursuit_evasion
init_from: pretrained/pe_mpc_256x2
total_world_steps: 30000000
level: 10
actor:
  kind: mpc
  mpc_constraints: safe
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
  normalize_inputs: false
