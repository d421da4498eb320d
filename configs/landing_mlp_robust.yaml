# Robust MA-AC-MLP landing (not a paper preset): fine-tuned at level 6 from the shipped
# level-6 policy in a perturbed world drawn per episode, wider than the transfer trials'
# (TransferConfig(), marlmpc.envs.landing.transfer): latency 0-2 control steps, 1.5x its
# mass, thrust, wheel-speed and motion-capture errors, the drone's state estimator in front
# of both actors; no delay compensation (an MLP has no model). The critic sees the exact
# state. The MLP sees its last two commands (actor.mlp_action_history: the latency is up to
# two steps), as learned flight policies are given their action history; the same run
# without it collapsed to hovering. docs/results/landing.md, "Robust landing".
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
init_from: pretrained/landing_mlp_256x2
level: 6
total_world_steps: 30000000
actor:
  kind: mlp
  mlp_mean: tanh
  mlp_action_history: 2
ppo:
  lr: 1.0e-4
  lr_end: 1.0e-5
