"""The vessel's parameters over MAVLink's parameter protocol: read-only, REAL32, answered from the rx thread."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from drivers.mavlink_core import MavEndpoint


class ParamServer:
    """PARAM_REQUEST_LIST (every value), PARAM_REQUEST_READ (by name, or by index when it is >= 0) and PARAM_SET,
    which is refused: counted as `param_read_only` and answered with the unchanged value, which tells the GCS.
    An unknown name or index gets no answer (as the protocol allows)."""

    KINDS = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})

    def __init__(self, ep: MavEndpoint, params: Mapping[str, float]) -> None:
        self.ep = ep
        # a GCS keeps re-requesting an empty parameter list, so there is always at least one
        self._params = list((params or {"SYSID_THISMAV": float(ep.system_id)}).items())

    def handle(self, m: Any) -> None:
        """Answer one message of KINDS."""
        kind = m.get_type()
        n = len(self._params)
        if kind == "PARAM_REQUEST_LIST":
            for i in range(n):
                self._send(i)
            return
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode("ascii", "replace")
        name = name.rstrip("\x00")
        idx = next((i for i, (k, _) in enumerate(self._params) if k == name), -1)
        if kind == "PARAM_REQUEST_READ" and m.param_index >= 0:
            idx = m.param_index if m.param_index < n else -1
        if kind == "PARAM_SET":
            self.ep.counters.reject("param_read_only")
        if idx >= 0:
            self._send(idx)  # for PARAM_SET: the unchanged value tells the GCS it was refused

    def _send(self, i: int) -> None:
        name, value = self._params[i]
        self.ep.send(
            self.ep.mav.param_value_encode(
                name.encode()[:16], float(value), mavlink2.MAV_PARAM_TYPE_REAL32, len(self._params), i
            )
        )
