"""reformation: formation control with moving-obstacle avoidance and topology recovery."""

__version__ = "0.1.0"
