"""The [drivers], [mavlink] and [can] config sections: defaults, validation, and a built-in vessel file."""

from __future__ import annotations

import pytest

from autopilot.config import SERVICE_SECTIONS, builtin_vessel_dict
from drivers.config import SECTIONS, default_drivers_config, drivers_config_from_dict
from planner.errors import ConfigError


def test_sections_are_the_reserved_ones_and_every_field_is_documented() -> None:
    assert set(SECTIONS) <= set(SERVICE_SECTIONS)
    for fields in SECTIONS.values():
        for f in fields:
            assert f.unit and f.doc and f.default is not None, f.key


def test_a_vessel_file_may_omit_every_driver_section() -> None:
    cfg = drivers_config_from_dict(builtin_vessel_dict(), "builtin")
    assert cfg == default_drivers_config()
    assert (cfg.drivers.thruster, cfg.can.interface, cfg.can.channel) == ("can", "socketcan", "can0")
    assert cfg.mavlink.gcs_url == "udpout:127.0.0.1:14550" and cfg.mavlink.signing_key_file == ""
    assert cfg.can.command_timeout_ns == 300_000_000


def test_values_are_read_and_typed() -> None:
    cfg = drivers_config_from_dict({
        "drivers": {"thruster": "mavlink"},
        "mavlink": {"gcs_url": "serial:/dev/ttyUSB0:57600", "system_id": 7, "origin_lat_deg": 42.36,
                    "signing_key_file": "/etc/riskpilot/mavlink.key"},
        "can": {"interface": "remote", "channel": "ws://127.0.0.1:54701/", "bitrate": 0},
    }, "v.toml")
    assert cfg.drivers.thruster == "mavlink" and cfg.mavlink.system_id == 7
    assert cfg.mavlink.origin_lat_deg == 42.36 and cfg.can.interface == "remote"


@pytest.mark.parametrize("data, match", [
    ({"can": {"interface": "vcan"}}, "can.interface"),
    ({"can": {"bitrat": 1}}, "unknown key 'can.bitrat'"),
    ({"can": {"interface": "remote", "channel": "hil"}}, "ws://"),
    ({"can": {"interface": "remote", "channel": "ws://127.0.0.1/"}}, "is not ws://HOST:PORT/"),        # no port
    ({"can": {"interface": "remote", "channel": "ws://127.0.0.1:99999/"}}, "port 1..65535"),
    ({"can": {"interface": "remote", "channel": "ws://127.0.0.1:54x01/"}}, "is not ws://HOST:PORT/"),
    ({"can": {"interface": "remote", "channel": "http://127.0.0.1:54701/"}}, "is not ws://HOST:PORT/"),
    ({"can": {"interface": "remote", "channel": "ws://:54701/"}}, "is not ws://HOST:PORT/"),         # no host
    ({"can": {"interface": "socketcan", "channel": "can0 "}}, "not a network interface name"),
    ({"can": {"interface": "socketcan", "channel": "can_adapter_on_usb0"}}, "not a network interface name"),
    ({"can": {"interface": "socketcan", "channel": "/dev/can0"}}, "not a network interface name"),
    ({"can": {"interface": "socketcan", "channel": ""}}, "not a network interface name"),
    ({"mavlink": {"gcs_url": "tcp:1.2.3.4:5760"}}, "mavlink.gcs_url"),
    ({"mavlink": {"gcs_url": "udpin:0.0.0.0:99999"}}, "port must be"),
    ({"mavlink": {"system_id": 0}}, "mavlink.system_id"),
    ({"mavlink": {"nav_url": "udp:x"}}, "mavlink.nav_url"),
    ({"drivers": {"thruster": "dronecan"}}, "drivers.thruster"),
    ({"can": {"command_timeout_s": 0.0}}, "command_timeout_s"),
])
def test_bad_values_name_the_file_and_key(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as e:
        drivers_config_from_dict(data, "boat.toml")
    assert "boat.toml" in str(e.value)


def test_docs_describe_every_field_with_its_default() -> None:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "drivers.md").read_text(encoding="utf-8")
    for name, fields in SECTIONS.items():
        assert f"### [{name}]" in text
        for f in fields:
            row = next((ln for ln in text.splitlines() if ln.startswith(f"| `{f.key}` |")), None)
            assert row is not None, f"{name}.{f.key} missing from docs/drivers.md"
            shown = f'"{f.default}"' if isinstance(f.default, str) else str(f.default)
            assert shown in row, f"{name}.{f.key}: docs do not show the default {shown}"


@pytest.mark.parametrize("interface, channel", [
    ("remote", "ws://127.0.0.1:54701/"), ("remote", "wss://boat.local:443/"), ("remote", "ws://[::1]:54701/"),
    ("socketcan", "can0"), ("socketcan", "vcan-hil.1"), ("virtual", "any name at all"), ("slcan", "/dev/ttyACM0"),
])
def test_good_can_channels_are_taken(interface: str, channel: str) -> None:
    cfg = drivers_config_from_dict({"can": {"interface": interface, "channel": channel}}, "boat.toml")
    assert (cfg.can.interface, cfg.can.channel) == (interface, channel)
