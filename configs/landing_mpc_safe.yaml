# Constraint-aware robust MA-AC-MPC landing (not a paper preset): the robust landing preset
# (landing_mpc_robust: the perturbed training world, the state estimator, one step of delay
# compensation, the drone's thrust-gain estimate, actor.mpc_thrust_adaptation_s: 2 s time
# constant, marlmpc.policies.mpc_adaptation) plus the drone's soft state constraints
# (actor.mpc_constraints: safe, marlmpc.envs.landing.constraints): a sink-rate and a tilt
# envelope that tighten with the height above the pad down to the landing criteria, held on
# the predictions of a model with the drone's estimated thrust gain. The rover's MPC
# carries neither. Fine-tunes at level 6 from the shipped robust policy. The shipped
# pretrained/landing_mpc_safe is not such a fine-tune: it is the parameters of the robust
# landing's first stage (run land_mpc_robust, trained without the thrust-gain estimate)
# with both switched on; the one fine-tune measured (from those parameters, constraints
# only) landed less often. docs/results/constraints.md.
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
init_from: pretrained/landing_mpc_robust
level: 6
total_world_steps: 30000000
actor:
  kind: mpc
  mpc_delay_steps: 1
  mpc_thrust_adaptation_s: 2.0
  mpc_constraints: safe
ppo:
  mpc_update: linearized
  lr: 1.0e-4
  lr_end: 1.0e-5
