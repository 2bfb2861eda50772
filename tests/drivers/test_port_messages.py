"""The port messages: frozen, `t_ns` first, units on every number (so the recorder can log them)."""

from __future__ import annotations

import dataclasses

import pytest

from autopilot import messages as M
from autopilot.schemas import encode, json_schema

MESSAGES = [c for c in vars(M).values() if isinstance(c, type) and dataclasses.is_dataclass(c)]
PARTS = {M.MissionItem, M.ThrusterLimits, M.StatusText, M.Refusal}  # parts of messages / configuration, answers: not stamped


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda c: c.__name__)
def test_message_is_frozen_stamped_first_and_has_a_schema(cls: type) -> None:
    assert cls.__dataclass_params__.frozen  # type: ignore[attr-defined]
    names = [f.name for f in dataclasses.fields(cls)]
    if cls not in PARTS:
        assert names[0] == "t_ns"
    schema = json_schema(cls)
    assert set(schema["properties"]) == set(names)


def test_messages_encode_as_json() -> None:
    nav = M.NavState(5, 1.0, 2.0, 0.1, 0.2, 0.0, 0.01, covariance=tuple(tuple(float(i == j) for j in range(6))
                                                                       for i in range(6)))
    assert encode(nav).startswith(b'{"t_ns":5,"x_m":1.0')
    assert b'"rejected":{"crc":2}' in encode(M.LinkStats(1, rejected={"crc": 2}))
    assert M.LinkStats(1, rejected={"a": 2, "b": 3}).rejected_total == 5
