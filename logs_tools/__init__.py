"""riskpilot.logs_tools — post-mission analysis of MCAP logs."""
