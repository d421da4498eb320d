"""A worked example task: two unicycle robots chase a fleeing point (``env``), with the
robot's MPC model and cost table (``model``); ``train.py`` trains it.

Importing ``unicycle_chase.env`` registers the environment ``"unicycle_chase"``.
"""
