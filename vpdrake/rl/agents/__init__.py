"""Agents for the view-planning environments: tabular Q-learning here, SB3 algorithms through configs."""
