# Our MAPPO with shared MLP actors on JaxMARL's MPE simple spread (3 agents, 5 discrete
# actions), with the hyperparameters of JaxMARL's MAPPO baseline for it
# (baselines/MAPPO/config/mappo_homogenous_rnn_mpe.yaml): 16 worlds x 128 steps, 4 epochs of
# 4 minibatches, lr 2e-3 annealed linearly to 0, clip 0.2, entropy 0.01, grad norm 0.5,
# layers of 128, no input or value normalization, value loss weight 0.25 (their 0.5 x 0.5).
# Their budget is 1e7 env steps; the peer comparison (docs/results/jaxmarl_simple_spread.md)
# ran both at 2e6. Measured: with our default input standardization at this lr the return
# fell from -27 to -69 in 2e5 steps (entropy collapsed); without it, it learns like theirs.
env: jaxmarl:MPE_simple_spread_v3
curriculum: false
total_world_steps: 2000000
checkpoint_every: 100
ppo:
  n_worlds: 16
  rollout_length: 128
  lr: 0.002
  lr_end: 0.0
  normalize_inputs: false
  normalize_values: false
  value_coef: 0.25
actor:
  kind: mlp
  hidden: [128, 128]
critic:
  hidden: [128, 128]
