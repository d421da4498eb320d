# Pursuit-evasion results, item 5: the pursuit_evasion_mpc preset with the curriculum's randomization off
# (no mass, inertia or disturbance draws at any level; Table 2's spawns and collision
# radii unchanged). An ablation, not a paper setting: it tests whether the level's
# physical draws, which cost the MPC evaders 7-10 points of their deterministic win rate
# against the MLP's 2 (docs/results/pursuit_evasion.md, item 5), are what slows their climb.
# marlmpc train --config docs/results/pursuit_evasion/ablations/pursuit_evasion_mpc_norand.yaml
env: pursuit_evasion
env_kwargs:
  randomize: false
name: pe_mpc_norand_s1
seed: 1
stop_level: 10
actor:
  kind: mpc
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
  normalize_inputs: false
