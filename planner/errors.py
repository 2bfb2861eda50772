"""Exception tree of riskpilot; every user-facing error is a RiskpilotError with one clear sentence."""


class RiskpilotError(Exception):
    """Base of every error that is the user's input, not a bug: the CLI prints it as one line."""


class ConfigError(RiskpilotError):
    """A vessel config or scenario value is missing, unknown, of the wrong type or out of range."""


class PlanParseError(RiskpilotError):
    """A plan code string does not parse."""


class ModelError(RiskpilotError):
    """The vessel model cannot do what was asked (no steady state, uncontrollable trim, ...)."""
