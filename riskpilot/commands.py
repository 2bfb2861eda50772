"""Where every subcommand is registered: each package that owns commands exposes register(subparsers)."""

from __future__ import annotations

import argparse
import importlib

# Modules owning subcommands, in help order.  A module is skipped only if it does not exist yet.
COMMAND_MODULES = (
    "riskpilot.plan_cmd",
    "hil_sim.cli",
    "riskpilot.service_cmd",
    "riskpilot.demo",
    "logs_tools.cli",
)


def register_all(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        mod.register(sub)
