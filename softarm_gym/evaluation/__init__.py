"""Evaluation: the fixed benchmark suite, policy comparison, reports and plots, the paper
reproduction, the rig fit, model figures, the speed benchmark and the trajectory check."""
