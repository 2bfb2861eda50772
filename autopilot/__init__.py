"""riskpilot.autopilot — the onboard program: clock, messages, ports, config, estimation, loop, recorder."""
