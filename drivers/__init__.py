"""riskpilot.drivers — wire protocols and transports (MAVLink, CAN) implementing autopilot's ports."""
