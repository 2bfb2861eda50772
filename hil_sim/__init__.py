"""riskpilot.hil_sim — nonlinear plant, thruster, waves, sensors, Monte Carlo; lockstep and real-time HIL."""
