"""marlmpc.policies."""
