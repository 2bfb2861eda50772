"""Exception tree of drivers/: user-facing failures to open or configure a link."""

from __future__ import annotations

from planner.errors import RiskpilotError


class DriverError(RiskpilotError):
    """A link could not be opened or used as configured."""


class BusOpenError(DriverError):
    """The CAN bus named in the config cannot be opened (no adapter, no kernel support, bad channel)."""


class BusUnreachableError(BusOpenError):
    """The configured CAN bus cannot be reached now, though the config may well be right: the python-can-remote
    server is not listening yet, the adapter is not plugged in (yet).  Worth retrying, unlike a plain BusOpenError
    (an interface that is not installed, no SocketCAN in the kernel, a channel python-can refuses)."""


class LinkOpenError(DriverError):
    """A MAVLink transport (UDP address, serial device) cannot be opened."""


class SigningKeyError(DriverError):
    """The MAVLink signing key file is missing, unsafe (group/world readable) or not 32 bytes."""


class LinkClosedError(DriverError):
    """A link was used after close()."""
