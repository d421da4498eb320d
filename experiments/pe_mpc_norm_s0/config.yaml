# resolved config of run 'pe_mpc_norm_s0'
name: pe_mpc_norm_s0
env: pursuit_evasion
env_kwargs: {}
level: 1
curriculum: true
curriculum_block_world_steps: 640000
curriculum_regress: null
total_world_steps: 256000000
max_minutes: 125.0
stop_level: null
stop_world_steps: 20000000
init_from: null
seed: 0
checkpoint_every: 10
ppo:
  n_worlds: 128
  rollout_length: 256
  epochs: 4
  minibatches: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  value_clip_eps: 0.2
  entropy_coef: 0.01
  entropy_reduction: mean
  value_coef: 1.0
  max_grad_norm: 0.5
  lr: 0.0003
  lr_end: 1.0e-05
  normalize_advantages: true
  normalize_values: true
  mpc_update: linearized
  normalize_inputs: true
actor:
  kind: mpc
  hidden:
  - 256
  - 256
  mlp_mean: linear
  mlp_action_history: 0
  log_std_init: null
  mpc_horizon: 2
  mpc_dt: 0.02
  drone_mass: 0.0406
  mpc_iterations: null
  mpc_hessian: model
  mpc_delay_steps: 0
  mpc_thrust_adaptation_s: 0.0
  mpc_constraints: null
  mpc_constraint_penalty: null
  mpc_cost: null
critic:
  hidden:
  - 256
  - 256
