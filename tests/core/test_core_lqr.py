"""Per-trim LQR: stabilising, a tiny Riccati residual, the same gains as python-control's slycot
solver (an independent Riccati code), position feedback only on the forward trims a, b, c."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import builtin_vessel_dict
from planner.errors import ConfigError, ModelError
from planner.lqr import design_lqr
from planner.trims import GRID, TrimLibrary, error_jacobian
from planner.vessel import VesselConfig, vessel_from_dict

LETTERS = list(GRID)


def design_problem(lib: TrimLibrary, letter: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (A, B, Q, R) the trim's LQR is designed on (analytic-risk.md 2.4), rebuilt from the config."""
    trim = lib[letter]
    q = lib.cfg.lqr
    A = error_jacobian(lib.model, trim.nu_r, trim.r_r, trim.e_off, np.zeros((2, 6)))
    R = np.diag([q.r_fx, q.r_fy])
    if trim.position_feedback:
        return A, np.vstack([lib.model.b, np.zeros((3, 2))]), np.diag([q.q_u, q.q_v, q.q_r, q.q_x, q.q_y, q.q_psi]), R
    return A[0:3, 0:3], lib.model.b, np.diag([q.q_u, q.q_v, q.q_r]), R


def care_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray) -> float:
    res = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T @ S) + Q
    return float(np.abs(res).max()) / max(1.0, float(np.abs(Q).max()), float(np.abs(S).max()))


@pytest.mark.parametrize("letter", LETTERS)
def test_every_trim_is_stabilised_with_a_tiny_riccati_residual(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    A, B, Q, R = design_problem(lib, letter)
    d = trim.lqr
    assert np.all(d.eigs.real < 0.0), d.eigs
    assert d.residual < 1e-9
    assert care_residual(A, B, Q, R, d.S) < 1e-9
    np.testing.assert_allclose(d.S, d.S.T, atol=0)
    assert np.linalg.eigvalsh(d.S).min() > 0.0
    np.testing.assert_allclose(d.K, np.linalg.solve(R, B.T @ d.S), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - B @ d.K)), np.sort_complex(d.eigs), atol=1e-12)


@pytest.mark.parametrize("letter", LETTERS)
def test_gains_match_python_control_slycot(lib: TrimLibrary, letter: str) -> None:
    control = pytest.importorskip("control", reason="python-control is not installed")
    pytest.importorskip("slycot", reason="slycot is not installed: control.lqr(method='slycot') unavailable")
    A, B, Q, R = design_problem(lib, letter)
    K, S, E = control.lqr(A, B, Q, R, method="slycot")
    trim = lib[letter]
    K_ours = trim.K if trim.position_feedback else trim.K[:, 0:3]
    np.testing.assert_allclose(K_ours, np.asarray(K), rtol=1e-8, atol=1e-8 * float(np.abs(K).max()))
    np.testing.assert_allclose(trim.lqr.S, np.asarray(S), rtol=1e-8, atol=1e-8 * float(np.abs(S).max()))
    np.testing.assert_allclose(np.sort_complex(trim.lqr.eigs), np.sort_complex(np.asarray(E)), atol=1e-8)


def _check_feedback(lib: TrimLibrary, with_position: str) -> None:
    for letter in LETTERS:
        trim = lib[letter]
        fed = letter in with_position
        assert trim.position_feedback is fed, letter
        assert trim.K.shape == (2, 6)
        if fed:
            assert np.abs(trim.K[:, 3:6]).max() > 0.1, letter
            # the along-track error is fed to the surge force, the cross-track/heading errors to F_y
            assert abs(trim.K[0, 3]) > 0.1 and abs(trim.K[1, 4]) > 0.1 and abs(trim.K[1, 5]) > 0.1
            assert np.linalg.eigvals(trim.A).real.max() < -0.1, letter     # the whole error is regulated
        else:
            np.testing.assert_array_equal(trim.K[:, 3:6], np.zeros((2, 3)), err_msg=letter)


def test_position_feedback_on_every_moving_trim_by_default(lib: TrimLibrary) -> None:
    """[lqr] position_feedback = 'abcghi': forward and reverse (the paper fed back position on a b c only;
    docs/risk-model.md says why the reverse trims have it here)."""
    assert lib.cfg.lqr.position_feedback == "abcghi"
    _check_feedback(lib, "abcghi")


def test_the_papers_choice_is_position_feedback_on_the_forward_trims_only(cfg: VesselConfig) -> None:
    paper = TrimLibrary(replace(cfg, lqr=replace(cfg.lqr, position_feedback="abc")))
    _check_feedback(paper, "abc")


@pytest.mark.parametrize("bad", ["abd", "ef", "aab", "x"])
def test_position_feedback_on_a_trim_without_surge_is_refused(bad: str) -> None:
    data = builtin_vessel_dict()
    data["lqr"]["position_feedback"] = bad
    with pytest.raises(ConfigError, match="'lqr.position_feedback' must be distinct letters from 'abcghi'"):
        vessel_from_dict(data, "v.toml")


@pytest.mark.parametrize("letter", ["a", "b", "c"])
def test_forward_trims_have_a_hurwitz_six_state_error_model(lib: TrimLibrary, letter: str) -> None:
    trim = lib[letter]
    eig = np.linalg.eigvals(trim.A)
    assert eig.real.max() < -0.1
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(trim.lqr.eigs), atol=1e-10)
    # h_max keeps h * max|Re lambda| <= 10 (analytic-risk.md 2.6 numerics) and at most 5 s
    assert trim.h_max <= min(5.0, 10.0 / np.abs(eig.real).max()) + 1e-12


def test_the_straight_trim_b_decouples_surge_from_sway_and_yaw(lib: TrimLibrary) -> None:
    K = lib["b"].K
    # surge force uses only u_e and x_e; lateral force only v_e, r_e, y_e, psi_e
    np.testing.assert_allclose(K[0, [1, 2, 4, 5]], 0.0, atol=1e-10)
    np.testing.assert_allclose(K[1, [0, 3]], 0.0, atol=1e-10)


def test_an_unstabilisable_pair_raises_model_error() -> None:
    A = np.diag([1.0, -1.0])          # the unstable mode x1 ...
    B = np.array([[0.0], [1.0]])      # ... is not reached by the input
    with pytest.raises(ModelError, match="'bad'"):
        design_lqr(A, B, np.eye(2), np.eye(1), name="bad")


def test_a_marginal_uncontrollable_mode_raises_model_error() -> None:
    A = np.array([[0.0, 0.0], [0.0, -1.0]])  # an integrator the input cannot move: no Re < 0 closed loop
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ModelError):
        design_lqr(A, B, np.eye(2), np.eye(1), name="integrator")


def test_a_double_integrator_design_is_the_textbook_gain() -> None:
    """x'' = u, Q = I, R = 1: K = [1, sqrt(3)], closed-loop poles of s^2 + sqrt(3) s + 1."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    d = design_lqr(A, B, np.eye(2), np.eye(1))
    np.testing.assert_allclose(d.K, [[1.0, np.sqrt(3.0)]], rtol=1e-12)
    np.testing.assert_allclose(np.sort_complex(d.eigs), np.sort_complex(np.roots([1.0, np.sqrt(3.0), 1.0])), atol=1e-12)
    assert d.residual < 1e-14


def test_a_thruster_too_weak_for_the_trims_is_one_sentence(tmp_path, capsys) -> None:
    """max_thrust_n below a used trim's steady thrust (turn trim 'a' needs 1.55 N at 0.15 m/s, 9 deg/s): refused
    naming the trim, its need and the field, through the CLI too (it planned normally before)."""
    import tomllib

    from autopilot.config import builtin_text
    from planner.schema import toml_literal
    from riskpilot.cli import main

    data = tomllib.loads(builtin_text("vessel.toml"))
    data["thruster"]["max_thrust_n"] = 1.2
    with pytest.raises(ModelError, match=r"trim 'a' needs 1.55 N of steady thrust .* thruster.max_thrust_n 1.2 N"):
        TrimLibrary(vessel_from_dict(data, "v.toml"))
    data["planner"]["trims"], data["planner"]["turn_trims"] = "bdefh", "df"   # what it uses: b 1.05 N, d f 1.04 N
    assert TrimLibrary(vessel_from_dict(data, "v.toml"))["b"].tau_ss[0] == pytest.approx(1.05, abs=1e-3)
    text = "\n".join(f"[{sec}]\n" + "\n".join(f"{k} = {toml_literal(v)}" for k, v in tab.items())
                     for sec, tab in data.items())
    (tmp_path / "weak.toml").write_text(text.replace("max_thrust_n = 1.2", "max_thrust_n = 0.5"))
    (tmp_path / "s.toml").write_text('name = "s"\nvessel = "weak.toml"\n[start]\nx_m = 0.0\ny_m = 0.0\nheading_deg = 0.0\n'
                                     '[goal]\nx_m = 3.0\ny_m = 0.0\nradius_m = 0.3\n')
    assert main(["plan", str(tmp_path / "s.toml")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "trim 'b' needs 1.05 N" in err and "max_thrust_n 0.5 N" in err
