"""marlmpc.mpc."""
