# Ablation of the published MPC evaders (pursuit_evasion_mpc): the same run, with
# observations and critic states standardized by running mean/std as the MLP presets do.
# Everything else is the published setting.
env: pursuit_evasion
actor:
  kind: mpc
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
  normalize_inputs: true
