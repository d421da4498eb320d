# Constraint-aware MA-AC-MPC landing (not a paper preset): the published landing MPC
# preset plus the drone's soft state constraints (actor.mpc_constraints: safe,
# marlmpc.envs.landing.constraints): a sink-rate and a tilt envelope that tighten with the
# height above the pad down to the landing criteria. The rover's MPC carries none.
# Fine-tuned at level 6 from the shipped level-6 policy. docs/results/constraints.md.
env: landing
init_from: pretrained/landing_mpc
level: 6
total_world_steps: 30000000
actor:
  kind: mpc
  mpc_constraints: safe
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
