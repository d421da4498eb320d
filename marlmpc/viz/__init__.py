"""Figures of the paper from evaluation results and training logs (matplotlib, Agg backend),
MuJoCo offscreen videos, and the Markdown/HTML report."""
