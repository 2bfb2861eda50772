"""Disturbance files: write -> read is bit-identical, replay returns exactly the record, bad files are one error."""

from __future__ import annotations

import json
import math
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from autopilot.config import load_vessel
from hil_sim.disturbance_file import (
    CHANNELS,
    DisturbanceFileError,
    DisturbanceRecord,
    ReplayDisturbance,
    read_disturbance,
    record_disturbance,
    write_disturbance,
)
from hil_sim.waves import BoxHull, Current, WaveDisturbance, irregular_sea, regular_wave
from hil_sim.waves_cli import main, paper_record
from planner.model import VesselModel

VESSEL = load_vessel(None)
HULL = BoxHull.from_vessel(VESSEL, 0.05)


def _live() -> WaveDisturbance:
    comp = irregular_sea(0.02, 0.6, seed=3, n_components=40).concat(regular_wave(0.02, freq_hz=2.4))
    return WaveDisturbance(comp, HULL, current=Current(0.02, 45.0))


@pytest.fixture(scope="module")
def record() -> DisturbanceRecord:
    return record_disturbance(_live(), 1500, 10_000_000, t0_ns=2_000_000_000, psi_rad=0.3,
                              source={"note": "test"})


def test_write_then_read_returns_bit_identical_arrays_and_header(tmp_path: Path, record: DisturbanceRecord) -> None:
    path = write_disturbance(tmp_path / "d.npz", record)
    back = read_disturbance(path)
    assert (back.t0_ns, back.dt_ns, back.n_samples) == (record.t0_ns, record.dt_ns, record.n_samples)
    for name in CHANNELS:
        assert getattr(back, name).tobytes() == getattr(record, name).tobytes(), name
    assert back.t_ns.tobytes() == record.t_ns.tobytes()
    assert back.source == {"note": "test"} and back.reference_pose["psi_deg"] == pytest.approx(math.degrees(0.3))


def test_writing_the_same_record_twice_gives_the_same_bytes(tmp_path: Path, record: DisturbanceRecord) -> None:
    a = write_disturbance(tmp_path / "a.npz", record).read_bytes()
    b = write_disturbance(tmp_path / "b.npz", record).read_bytes()
    assert a == b


def test_file_header_is_self_describing_json(tmp_path: Path, record: DisturbanceRecord) -> None:
    path = write_disturbance(tmp_path / "d.npz", record)
    with np.load(path) as z:
        head = json.loads(z["header"].tobytes().decode("utf-8"))
        assert z["t_ns"].dtype == np.int64
    assert head["format"] == "riskpilot-disturbance" and head["version"] == 1
    assert head["sample_rate_hz"] == 100.0 and head["units"]["n_nm"] == "N m" and head["n_samples"] == 1500


def test_recorded_values_are_the_live_forces_at_the_reference_pose(record: DisturbanceRecord) -> None:
    live = _live()
    for k in (0, 1, 777, 1499):
        t = record.t0_ns + k * record.dt_ns
        assert live.forces(t, 0.0, 0.0, 0.3) == (record.x_n[k], record.y_n[k], record.n_nm[k])
        assert live.current_ne_mps(t) == (record.current_n_mps[k], record.current_e_mps[k])


def test_replay_on_the_file_grid_returns_exactly_every_sample(tmp_path: Path, record: DisturbanceRecord) -> None:
    rep = ReplayDisturbance.from_file(write_disturbance(tmp_path / "d.npz", record), strict=True)
    got = np.array([rep.forces(int(t), 5.0, -3.0, 1.0) for t in record.t_ns])
    assert got[:, 0].tobytes() == record.x_n.tobytes()
    assert got[:, 1].tobytes() == record.y_n.tobytes()
    assert got[:, 2].tobytes() == record.n_nm.tobytes()
    assert np.array([rep.elevation(int(t), 0.0, 0.0) for t in record.t_ns]).tobytes() == record.zeta_m.tobytes()


def test_replay_holds_each_sample_until_the_next_and_strict_rejects_off_grid_times(
        record: DisturbanceRecord) -> None:
    rep, strict = ReplayDisturbance(record), ReplayDisturbance(record, strict=True)
    t5 = record.t0_ns + 5 * record.dt_ns
    assert rep.forces(t5 + record.dt_ns - 1, 0.0, 0.0, 0.0) == rep.forces(t5, 0.0, 0.0, 0.0)
    assert rep.forces(t5 + record.dt_ns, 0.0, 0.0, 0.0)[0] == record.x_n[6]
    with pytest.raises(DisturbanceFileError, match="grid"):
        strict.forces(t5 + 1, 0.0, 0.0, 0.0)
    with pytest.raises(DisturbanceFileError, match="before"):
        rep.forces(record.t0_ns - 1, 0.0, 0.0, 0.0)


def test_replay_end_rules(record: DisturbanceRecord) -> None:
    past = record.end_ns + 3 * record.dt_ns
    with pytest.raises(DisturbanceFileError, match="past the record's end"):
        ReplayDisturbance(record).forces(past, 0.0, 0.0, 0.0)
    assert ReplayDisturbance(record, end="hold").forces(past, 0.0, 0.0, 0.0)[1] == record.y_n[-1]
    assert ReplayDisturbance(record, end="repeat").forces(past, 0.0, 0.0, 0.0)[1] == record.y_n[3]
    with pytest.raises(DisturbanceFileError):
        ReplayDisturbance(record, end="loop")


def test_replay_broadcasts_to_many_vessels(record: DisturbanceRecord) -> None:
    rep = ReplayDisturbance(record)
    fx, _, mz = rep.forces(record.t0_ns, np.zeros(4), np.zeros(4), np.zeros(4))
    assert fx.shape == (4,) and np.all(fx == record.x_n[0]) and np.all(mz == record.n_nm[0])
    extra = rep.extra_forces(record.t0_ns, np.zeros((4, 2)), np.zeros(4))
    assert extra.shape == (4, 3) and np.all(extra[:, 1] == record.y_n[0])


def _fly(rep: ReplayDisturbance, t0_ns: int, steps: int) -> np.ndarray:
    """A toy closed loop (3-DOF model, constant thrust, Euler at the file's step) driven by replay."""
    model = VesselModel(VESSEL.model)
    nu, eta, h = np.zeros(3), np.zeros(3), 0.01
    out = np.empty((steps, 6))
    for k in range(steps):
        t = t0_ns + k * 10_000_000
        X, Y, N = rep.forces(t, float(eta[0]), float(eta[1]), float(eta[2]))
        nu_dot = model.accel(nu, np.array([1.0, 0.05])) + np.array([X, Y, N]) / model.m
        c, s = math.cos(eta[2]), math.sin(eta[2])
        eta = eta + h * np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
        nu = nu + h * nu_dot
        out[k] = (*nu, *eta)
    return out


def test_replaying_a_file_twice_gives_the_same_trajectory_bit_for_bit(tmp_path: Path,
                                                                      record: DisturbanceRecord) -> None:
    path = write_disturbance(tmp_path / "d.npz", record)
    a = _fly(ReplayDisturbance.from_file(path), record.t0_ns, 1500)
    b = _fly(ReplayDisturbance.from_file(path), record.t0_ns, 1500)
    c = _fly(ReplayDisturbance(record), record.t0_ns, 1500)
    assert a.tobytes() == b.tobytes() == c.tobytes()
    assert np.abs(a[:, 4]).max() > 0.0          # it went somewhere


def _rewrite(src: Path, dst: Path, **changes: np.ndarray) -> Path:
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    np.savez(dst, **arrays)
    return dst


def test_bad_files_raise_one_error_naming_the_file(tmp_path: Path, record: DisturbanceRecord) -> None:
    good = write_disturbance(tmp_path / "good.npz", record)
    with pytest.raises(DisturbanceFileError, match="no such"):
        read_disturbance(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DisturbanceFileError, match="text.npz"):
        read_disturbance(tmp_path / "text.npz")
    with np.load(good) as z:
        head = json.loads(z["header"].tobytes())
    bad_version = _rewrite(good, tmp_path / "v2.npz", header=np.frombuffer(
        json.dumps({**head, "version": 2}).encode(), dtype=np.uint8))
    with pytest.raises(DisturbanceFileError, match="version 2"):
        read_disturbance(bad_version)
    t = record.t_ns.copy()
    t[10] += 1
    with pytest.raises(DisturbanceFileError, match="uniform grid"):
        read_disturbance(_rewrite(good, tmp_path / "jitter.npz", t_ns=t))
    with pytest.raises(DisturbanceFileError, match="x_n"):
        read_disturbance(_rewrite(good, tmp_path / "short.npz", x_n=record.x_n[:-1]))
    with zipfile.ZipFile(tmp_path / "nohead.npz", "w") as zf:
        zf.writestr("t_ns.npy", b"")
    with pytest.raises(DisturbanceFileError, match="header|not a disturbance"):
        read_disturbance(tmp_path / "nohead.npz")


def test_shipped_paper_series_is_packaged_small_and_regenerates() -> None:
    res = resources.files("hil_sim").joinpath("data", "waves_paper_60s.npz")
    with resources.as_file(res) as path:
        assert path.stat().st_size < 500_000
        rec = read_disturbance(path)
    assert rec.n_samples == 6000 and rec.dt_ns == 10_000_000
    assert rec.source["sea"]["regular"]["freq_hz"] == 2.4
    fresh = paper_record()
    for name in CHANNELS:   # same arithmetic: equal to rounding on any numpy build
        np.testing.assert_allclose(getattr(fresh, name), getattr(rec, name), rtol=1e-9, atol=1e-12)
    assert rec.y_n.mean() > 0.05      # the beam sea from port drifts the hull to starboard


# ---- the CLI ----------------------------------------------------------------------------------


def test_cli_writes_a_jonswap_file_and_prints_one_summary_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "j.npz"
    rc = main(["waves", "--kind", "jonswap", "--hs", "0.03", "--tp", "0.6", "--duration", "300", "--dt", "0.02",
               "--seed", "1", "-o", str(out)])
    text = capsys.readouterr().out.strip()
    assert rc == 0 and len(text.splitlines()) == 1 and "Hs 0.03" in text and "15000 samples" in text
    rec = read_disturbance(out)
    assert rec.n_samples == 15000 and rec.source["sea"]["seed"] == 1


def test_cli_writes_the_paper_regular_wave(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.npz"
    assert main(["waves", "--kind", "regular", "--freq-hz", "2.4", "--height-m", "0.02", "--wavelength-m", "0.27",
                 "--duration", "10", "-o", str(out)]) == 0
    assert "regular wave H 0.02 m" in capsys.readouterr().out
    assert np.max(read_disturbance(out).zeta_m) == pytest.approx(0.01, abs=1e-6)


def test_cli_a_negative_seed_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """(a traceback from numpy's seeding before)"""
    with pytest.raises(SystemExit) as info:
        main(["waves", "--kind", "pm", "--hs", "0.03", "--tp", "0.6", "--seed", "-3", "-o", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "--seed: must be at least 0, got -3" in err and "Traceback" not in err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("args,words", [
    (["--kind", "regular"], "exactly one of --freq-hz or --period-s"),
    (["--kind", "jonswap", "--hs", "0.03"], "needs both --hs"),
    (["--kind", "jonswap", "--hs", "0.03", "--tp", "0.6", "--dt", "0"], "--dt"),
    (["--kind", "pm", "--hs", "0.03", "--tp", "-1"], "--tp"),
    (["--kind", "jonswap", "--hs", "0.03", "--tp", "0.6", "--duration", "0.1"], "samples"),
    (["--kind", "regular", "--freq-hz", "2.4", "--vessel", "/nonexistent.toml"], "no such file"),
    # non-finite angles wrote a file of NaN with numpy warnings (exit 0) that the reader then refused
    (["--kind", "regular", "--freq-hz", "2.4", "--direction-from-deg", "inf"], "--direction-from-deg must be a finite"),
    (["--kind", "pm", "--hs", "0.03", "--tp", "0.6", "--heading-deg", "nan"], "--heading-deg must be a finite"),
    (["--kind", "regular", "--freq-hz", "2.4", "--current-mps", "0.1", "--current-to-deg", "inf"],
     "--current-to-deg must be a finite"),
    # the [sim] tables' own limits (accepted before: a 1 MHz wave sampled at 100 Hz, 1 km high, in air)
    (["--kind", "regular", "--freq-hz", "1e6"], "--freq-hz: 'sim.waves.freq_hz' = 1e+06 is out of range [0.01, 20] Hz"),
    (["--kind", "regular", "--period-s", "1e-4"], "--period-s: 'sim.waves.freq_hz' = 10000 is out of range"),
    (["--kind", "regular", "--freq-hz", "2.4", "--height-m", "1000"], "--height-m: 'sim.waves.height_m' = 1000"),
    (["--kind", "jonswap", "--hs", "0.03", "--tp", "100"], "--tp: 'sim.waves.tp_s' = 100 is out of range [0.05, 30] s"),
    (["--kind", "regular", "--freq-hz", "2.4", "--rho", "1.2"], "--rho: 'sim.wave_forces.rho_kg_m3' = 1.2 is out of"),
    (["--kind", "regular", "--freq-hz", "2.4", "--current-mps", "50"], "--current-mps: 'sim.current.speed_mps' = 50"),
    # a wave at or above half the sampling rate aliases to a slow one (20 Hz sampled at 10 Hz: a standing value)
    (["--kind", "regular", "--freq-hz", "20", "--dt", "0.1", "--duration", "60"],
     "--dt 0.1 s samples at 10 Hz, too slow for the sea's highest wave frequency 20 Hz"),
    (["--kind", "pm", "--hs", "0.03", "--tp", "0.6", "--dt", "0.1", "--duration", "60"], "use --dt below"),
    # options of the other sea kind were ignored silently (the same file as without them)
    (["--kind", "regular", "--freq-hz", "2.4", "--components", "50", "--spreading-s", "4"],
     "--spreading-s, --components are not for --kind regular: --kind regular takes --freq-hz or --period-s"),
    (["--kind", "regular", "--freq-hz", "2.4", "--hs", "0.03"], "--hs is not for --kind regular"),
    (["--kind", "jonswap", "--hs", "0.03", "--tp", "0.6", "--height-m", "0.1"],
     "--height-m is not for --kind jonswap: --kind jonswap takes --hs, --tp, --gamma, --spreading-s, --components"),
    (["--kind", "pm", "--hs", "0.03", "--tp", "0.6", "--wavelength-m", "0.3", "--period-s", "1"],
     "--period-s, --wavelength-m are not for --kind pm: --kind pm takes --hs, --tp, --spreading-s, --components"),
    (["--kind", "pm", "--hs", "0.03", "--tp", "0.6", "--gamma", "3.3"],
     "--gamma is not for --kind pm: a Pierson-Moskowitz sea has gamma 1"),
])
def test_cli_bad_arguments_give_one_sentence_and_nonzero_exit(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                              args: list[str], words: str) -> None:
    rc = main(["waves", *args, "-o", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and words in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "x.npz").exists()
