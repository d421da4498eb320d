"""marlmpc.dynamics."""
