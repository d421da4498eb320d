# Robust MA-AC-MPC landing (not a paper preset): fine-tuned at level 6 from the shipped
# level-6 policy in a perturbed world drawn per episode, wider than the transfer trials'
# (TransferConfig(), marlmpc.envs.landing.transfer): latency 0-2 control steps, 1.5x its
# mass, thrust, wheel-speed and motion-capture errors, the drone's state estimator in front
# of both actors; the drone's MPC compensates one step of latency (actor.mpc_delay_steps)
# and plans with an online estimate of its thrust gain (actor.mpc_thrust_adaptation_s, a 2 s
# time constant, marlmpc.policies.mpc_adaptation). The critic sees the exact state.
# The shipped policy trained in two stages: this preset without the thrust estimate
# (--actor.mpc-thrust-adaptation-s 0) for 11.01M world-steps, then with it for 10M from that
# (--init-from, --total-world-steps 10000000). docs/results/landing.md, "Robust landing".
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
init_from: pretrained/landing_mpc
level: 6
total_world_steps: 30000000
actor:
  kind: mpc
  mpc_delay_steps: 1
  mpc_thrust_adaptation_s: 2.0
ppo:
  mpc_update: linearized
  lr: 1.0e-4
  lr_end: 1.0e-5
