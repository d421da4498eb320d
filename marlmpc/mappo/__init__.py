"""marlmpc.mappo."""
