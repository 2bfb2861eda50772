"""riskpilot — the face: the `riskpilot` console script and the composition root."""

__version__ = "0.1.0"
