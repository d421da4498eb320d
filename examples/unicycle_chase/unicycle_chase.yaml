# The unicycle chase (examples/unicycle_chase): two unicycle pursuers, one shared actor,
# catch a fleeing point. Only what differs from TrainConfig's defaults; train.py sets
# actor.kind (mpc or mlp), the name and the length.
env: unicycle_chase
total_world_steps: 2048000
curriculum_block_world_steps: 40960
ppo:
  n_worlds: 64
  rollout_length: 64
  epochs: 4
  minibatches: 4
  lr: 1.0e-3
actor:
  hidden: [64, 64]
  log_std_init: -1.0
  mpc_horizon: 5
  mpc_dt: 0.1
  mpc_iterations: 15
critic:
  hidden: [64, 64]
