# resolved config of run 'land_mlp_s0'
name: land_mlp_s0
env: landing
env_kwargs: {}
level: 1
curriculum: true
curriculum_block_world_steps: 640000
curriculum_regress: null
total_world_steps: 153600000
max_minutes: 78.0
stop_level: null
stop_world_steps: null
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
  entropy_reduction: sum
  value_coef: 1.0
  max_grad_norm: 0.5
  lr: 0.0003
  lr_end: 1.0e-05
  normalize_advantages: true
  normalize_values: true
  mpc_update: resolve
  normalize_inputs: true
actor:
  kind: mlp
  hidden:
  - 256
  - 256
  mlp_mean: tanh
  log_std_init: null
  mpc_horizon: 2
  mpc_dt: 0.02
  drone_mass: 0.0406
  mpc_iterations: null
  mpc_cost: null
critic:
  hidden:
  - 256
  - 256
