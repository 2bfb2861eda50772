"""riskpilot.planner — pure computation: vessel model, trims, LQR, analytic error statistics, risk, search.

Pure: no I/O, no clock, no globals. Imports numpy and scipy only.
"""
