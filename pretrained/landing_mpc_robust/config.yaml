# resolved config of run 'land_mpc_robust_adapt': the second stage of the robust landing,
# 10M world-steps with the thrust-gain estimate on, from the first stage's parameters (run
# 'land_mpc_robust', 11.01M world-steps from pretrained/landing_mpc without the estimate,
# shipped as pretrained/landing_mpc_robust before; docs/results/landing/robust_runs/)
name: land_mpc_robust_adapt
env: landing
env_kwargs:
  transfer:
    mass_error: 0.15
    thrust_error: 0.075
    latency_steps: 2
    latency_min_steps: 0
    position_noise: 0.0015
    attitude_noise: 0.015
    velocity_noise: 0.03
    heading_noise: 0.015
    yaw_rate_noise: 0.03
    accel_noise: 0.075
    wheel_speed_error: 0.075
level: 6
curriculum: true
curriculum_block_world_steps: 640000
curriculum_regress: null
total_world_steps: 10000000
max_minutes: 110.0
stop_level: null
stop_world_steps: null
init_from: pretrained/landing_mpc_robust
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
  lr: 0.0001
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
  mpc_delay_steps: 1
  mpc_thrust_adaptation_s: 2.0
  mpc_constraints: null
  mpc_constraint_penalty: null
  mpc_cost: null
critic:
  hidden:
  - 256
  - 256
