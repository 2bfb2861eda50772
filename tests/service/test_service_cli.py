"""The config of `riskpilot run` (deploy/vessel.toml loads, every field documented), bad configs, `riskpilot demo`."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from _service_helpers import REPO, VESSEL_EXAMPLE

from planner.errors import ConfigError
from riskpilot.cli import main
from riskpilot.service_config import load_service_config, reference_markdown

DOCS = ("vessel-config.md", "onboard.md", "drivers.md", "service.md")
_HEADING = re.compile(r"^#+ .*?`?\[([a-z_.]+)\]`?")
_ROW = re.compile(r"^\| `([a-z_0-9]+)` \|")


def documented_keys() -> dict[str, set[str]]:
    """section -> keys with a table row under a heading naming `[section]`, over the docs that own sections."""
    out: dict[str, set[str]] = {}
    for name in DOCS:
        section = None
        for line in (REPO / "docs" / name).read_text(encoding="utf-8").splitlines():
            m = _HEADING.match(line)
            if m:
                section = m.group(1)
                continue
            if line.startswith("#"):
                section = None
                continue
            r = _ROW.match(line)
            if r and section:
                out.setdefault(section, set()).add(r.group(1))
    return out


def test_the_example_config_loads_with_every_section():
    data = tomllib.loads(VESSEL_EXAMPLE.read_text(encoding="utf-8"))
    assert set(data) == {"hull", "model", "thruster", "noise", "trims", "lqr", "planner", "loop", "failsafe",
                         "estimator", "drivers", "mavlink", "can", "logging", "mission"}
    cfg = load_service_config(VESSEL_EXAMPLE, environ={})
    assert cfg.world.name == "two-islands" and len(cfg.world.obstacles) == 2 and cfg.world.bounds is not None
    assert cfg.drivers.can.interface == "remote" and cfg.drivers.mavlink.nav_url == "udpin:127.0.0.1:14551"
    assert cfg.log_dir == Path("riskpilot-logs") and cfg.log_dir_from == "[logging] dir"
    assert cfg.failsafe.risk_budget == 0.35
    r = cfg.resolved()
    assert r["loop"]["rate_hz"] == 20.0 and r["vessel"]["hull"]["name"] == "riskpilot-icebreaker-1.25m"


def test_every_field_of_the_example_is_explained_and_documented():
    data = tomllib.loads(VESSEL_EXAMPLE.read_text(encoding="utf-8"))
    docs = documented_keys()
    missing = [f"[{sec}] {key}" for sec, table in data.items() for key in table if key not in docs.get(sec, set())]
    assert not missing, f"keys of deploy/vessel.toml no doc table lists: {missing}"
    # ... and each line setting a key carries its own comment with the unit in brackets
    uncommented = []
    for line in VESSEL_EXAMPLE.read_text(encoding="utf-8").splitlines():
        if re.match(r"^[a-z_0-9]+ = ", line) and not re.search(r"#\s*\[[^\]]+\]", line):
            uncommented.append(line)
    assert not uncommented, uncommented


def test_the_generated_tables_in_service_md_are_in_step():
    text = (REPO / "docs" / "service.md").read_text(encoding="utf-8")
    body = text.split("<!-- BEGIN GENERATED: riskpilot.service_config.reference_markdown() -->\n")[1]
    body = body.split("<!-- END GENERATED -->")[0]
    assert body.strip() == reference_markdown().strip()


def test_log_dir_precedence(tmp_path: Path):
    env = {"LOGS_DIRECTORY": str(tmp_path / "sd") + ":/other"}
    assert load_service_config(VESSEL_EXAMPLE, log_dir=str(tmp_path / "cli"), environ=env).log_dir == tmp_path / "cli"
    c = load_service_config(VESSEL_EXAMPLE, environ=env)
    assert c.log_dir == tmp_path / "sd" and c.log_dir_from == "$LOGS_DIRECTORY"


def test_scenario_option_and_open_water(tmp_path: Path):
    assert load_service_config(VESSEL_EXAMPLE, scenario="harbour", environ={}).world.name == "harbour"
    p = tmp_path / "v.toml"
    p.write_text(VESSEL_EXAMPLE.read_text(encoding="utf-8").replace('scenario = "two-islands"', 'scenario = ""'))
    w = load_service_config(p, environ={}).world
    assert w.obstacles == () and w.bounds is None


@pytest.mark.parametrize("edit, needle", [
    (("rate_hz = 20.0", "rate_hz = 500.0"), "'loop.rate_hz'"),
    (("risk_budget = 0.35", "risk_budget = 1.5"), "'failsafe.risk_budget'"),
    (("q_scale = 1.0", "q_scal = 1.0"), "'estimator.q_scal'"),
    (('interface = "remote"', 'interface = "bogus"'), "'can.interface'"),
    (('compression = "zstd"', 'compression = "gzip"'), "'logging.compression'"),
    (('scenario = "two-islands"', 'scenario = "nowhere.toml"'), "mission.scenario"),
    (('state_source = "mavlink"', 'state_source = "sim"'), "'drivers.state_source'"),
    (("m_u_kg = 22.0", "m_u_kg = -1.0"), "'model.m_u_kg'"),
])
def test_bad_fields_are_one_error_naming_the_key(tmp_path: Path, edit: tuple[str, str], needle: str):
    p = tmp_path / "v.toml"
    text = VESSEL_EXAMPLE.read_text(encoding="utf-8")
    assert edit[0] in text
    p.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError) as exc:
        load_service_config(p, environ={})
    msg = str(exc.value)
    assert needle in msg and str(p) in msg and "\n" not in msg, msg


def test_bad_config_via_main_is_exit_2_and_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "unknown.toml").write_text(VESSEL_EXAMPLE.read_text(encoding="utf-8") + "\n[bogus]\nx = 1\n")
    (tmp_path / "logdir").write_text("a file, not a directory")
    cases = [["--config", str(tmp_path / "missing.toml")], ["--config", str(tmp_path / "unknown.toml")],
             ["--config", str(VESSEL_EXAMPLE), "--log-dir", str(tmp_path / "logdir")]]
    for args in cases:
        assert main(["run", *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("riskpilot: error: "), (args, err)


def test_an_output_directory_that_is_a_file_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """mkdir's EEXIST was the whole reason: 'cannot create it (File exists)'."""
    (tmp_path / "plain").write_text("a file, not a directory")
    for args, fragment in ((["run", "--config", str(VESSEL_EXAMPLE), "--log-dir", str(tmp_path / "plain")],
                            f"log directory {tmp_path / 'plain'}: exists and is not a directory"),
                           (["demo", "--out", str(tmp_path / "plain")],
                            f"--out {tmp_path / 'plain'}: exists and is not a directory")):
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"riskpilot: error: {fragment}" in err[0], (args, err)


def test_a_meaningless_duration_is_a_usage_error(capsys: pytest.CaptureFixture[str]):
    for value in ("-1", "0", "nan", "soon"):
        with pytest.raises(SystemExit) as info:
            main(["run", "--config", str(VESSEL_EXAMPLE), "--duration", value])
        err = capsys.readouterr().err
        assert info.value.code == 2 and "argument --duration:" in err and "Traceback" not in err, (value, err)


def test_bad_config_process_exit_2_one_line_no_traceback(tmp_path: Path):
    p = tmp_path / "broken.toml"
    p.write_text("[loop\nrate_hz = 20\n")
    proc = subprocess.run([sys.executable, "-m", "riskpilot", "run", "--config", str(p)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and str(p) in lines[0], proc.stderr
    assert proc.stdout == ""


def test_demo_writes_the_files_it_prints(tmp_path: Path):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "riskpilot", "demo", "--out", str(out)], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    printed = {}
    for line in proc.stdout.splitlines():
        m = re.match(r"^(MCAP log|report|report \(JSON\)|report \(HTML\))\s+(\S+)$", line)
        if m:
            printed[m.group(1)] = Path(m.group(2))
    assert set(printed) == {"MCAP log", "report", "report (JSON)", "report (HTML)"}, proc.stdout
    for path in printed.values():
        assert path.is_file() and path.stat().st_size > 0 and path.parent == out
    import json

    rep = json.loads(printed["report (JSON)"].read_text())
    assert rep["goal_reached"] is True and rep["collided"] is False and rep["missing_cycles"] == 0
    assert rep["plan"] and 0.0 <= rep["p_hit"] <= 1.0 and rep["min_clearance_m"] > 0
    assert set(rep["truth_bands"]) == {"cross", "along"}
    md = printed["report"].read_text()
    assert "within 1σ" in md and str(printed["MCAP log"]) in md
    assert "reached the goal" in proc.stdout.splitlines()[-5]
