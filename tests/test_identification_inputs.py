"""Identification's bad inputs (issue 23): logs outside the robot's limits (degrees, millimetres), poorly excited
estimates, and every error message of the drive-log loader and of ``scaralab identify`` held to the message rules
(``helpers.assert_clean_message``: no repr, no source path, no doubled path, each value with its unit).

The logs are synthetic: the true robot's inverse dynamics plus friction along a seeded Fourier motion
(``test_identification.Fourier``), at 500 Hz so the files stay small, with seeded white torque noise where the
statistics matter.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers import assert_clean_message
from test_identification import TRUE, Fourier, _synthetic_log, _write_csv
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.errors import ConfigFileError, ParameterError, PoorlyExcitedError, ScaralabError
from scaralab.identification import DriveLog, identified_robot, identify, validate
from scaralab.identification.estimate import BOUND_TOLERANCE, POORLY_EXCITED
from scaralab.io.drive_log import load_drive_log
from scaralab.model.regressor import base_parameters

RATE = 500.0
KT = np.array([d.motor.torque_constant for d in TRUE.drives.as_tuple()])
DEG = np.array([180 / np.pi, 180 / np.pi, 180 / np.pi, 1.0])


def _log(traj=None, *, noise=0.0, seed=0, name="synthetic"):
    log = _synthetic_log(TRUE, traj or Fourier(periods=1), rate=RATE)
    tau = log.tau + noise * KT * np.random.default_rng(seed).normal(size=log.tau.shape)
    return DriveLog(log.t, log.q, tau, name=name)


def _head(log, seconds):
    n = int(round(seconds * RATE))
    return DriveLog(log.t[:n], log.q[:n], log.tau[:n], log.source, log.name)


def _refusal(exc_type, fn, *args, **kwargs) -> str:
    with pytest.raises(exc_type) as info:
        fn(*args, **kwargs)
    text = str(info.value)
    assert_clean_message(text, units=True)
    return text


# ---- positions and speeds against the robot's limits ------------------------------------------------------------
def test_a_log_in_degrees_is_refused_naming_the_column_the_value_the_limits_and_the_cause():
    log = _log()
    deg = DriveLog(log.t, log.q * DEG, log.tau, name="deg")
    text = _refusal(ParameterError, identify, deg, TRUE, period=5.0)
    x = deg.q[:, 0]
    k = int(np.argmax(np.maximum(-3.3 - x, x - 3.3)))  # the farthest outside
    assert text.startswith("deg: 3 problems:") and f"q_shoulder = {x[k]:.6g} rad at t = {deg.t[k]:.6g} s" in text
    assert "[-3.3, 3.3] rad" in text and "limits.shoulder.position" in text and "degrees" in text
    assert "q_elbow" in text and "q_z" not in text  # every axis out of its limits is named; z is in metres
    # the second log of a validation is held to the same limits
    ident = identify(log, TRUE, period=5.0)
    assert "degrees" in _refusal(ParameterError, validate, ident, deg, period=5.0)


def test_a_small_motion_in_degrees_is_refused_by_the_speed_limits():
    # 2° of motion lies inside the joint limits read as radians, but its speed (×57) does not
    fast = Fourier(period=0.5, periods=4, amplitude=(0.05, 0.05, 0.05, 0.002))
    log = _log(fast)
    deg = DriveLog(log.t, log.q * DEG, log.tau, name="deg")
    assert np.all(np.abs(deg.q[:, :3]) < 3.0)
    identify(log, TRUE, period=0.5)  # in radians: accepted
    text = _refusal(ParameterError, identify, deg, TRUE, period=0.5)
    assert "d(q_shoulder)/dt = " in text and "speed limit 6 rad/s" in text and "limits.shoulder.velocity" in text
    assert "degrees" in text and "q_z" not in text


def test_a_z_axis_in_millimetres_is_refused_naming_the_cause():
    log = _log()
    mm = DriveLog(log.t, log.q * [1, 1, 1, 1000], log.tau, name="mm")
    text = _refusal(ParameterError, identify, mm, TRUE, period=5.0)
    assert "q_z = " in text and "[0, 0.35] m" in text and "millimetres" in text and "q_shoulder" not in text


def test_currents_in_milliamps_and_torques_beyond_the_drive_are_refused(tmp_path):
    log = _log()
    path = tmp_path / "ma.csv"
    _write_csv(path, log, current_kt=KT / 1000)  # the currents ×1000: milliamps
    text = _refusal(ParameterError, identify, load_drive_log(path, TRUE), TRUE, period=5.0)
    assert "current_shoulder = " in text and " A at t = " in text and "peak current 20 A of drives.shoulder" in text
    assert "currents in mA" in text and "tau_" not in text
    big = DriveLog(log.t, log.q, log.tau * [1, 1, 1, 30], name="big")  # z: 30 × its force, under 1000 ×
    text = _refusal(ParameterError, identify, big, TRUE, period=5.0)
    assert "tau_z = " in text and "effort limit 600 N" in text and "another scale" in text and "shoulder" not in text


# ---- poorly excited estimates -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def noisy():
    """Three periods of the excitation with 0.05 A of current noise on every axis."""
    return _log(Fourier(periods=3), noise=0.05, name="noisy")


def test_a_well_excited_log_passes_and_its_first_second_is_refused_naming_the_parameters(noisy):
    ident = identify(noisy, TRUE, period=5.0)
    assert ident.warnings == () and np.max(ident.relative_std) < POORLY_EXCITED  # measured: 0.13 (fv_shoulder)
    short = _head(noisy, 0.8)
    with pytest.raises(PoorlyExcitedError) as info:
        identify(short, TRUE)
    err = info.value
    text = str(err)
    assert_clean_message(text, units=True)
    assert err.threshold == POORLY_EXCITED and err.relative_std
    assert all(v > POORLY_EXCITED for v in err.relative_std.values())
    for name, rel in err.relative_std.items():
        assert f"{name} {rel:.6g}" in text
    assert "allow_poorly_excited" in text and "--allow-poorly-excited" in text
    # allowed: the same estimate, written, with the refusal's parameters in its warning
    allowed = identify(short, TRUE, allow_poorly_excited=True)
    poor = {n for n, r in zip(allowed.names, allowed.relative_std) if r > POORLY_EXCITED}
    assert poor == set(err.relative_std) and len(allowed.warnings) == 1
    assert all(name in allowed.warnings[0] for name in poor)
    # and it was right to refuse: the short log's estimate is far from the truth, the long one's is not
    truth = base_parameters(TRUE)
    assert np.max(np.abs(allowed.beta - truth)[:7] / np.abs(truth[:7])) > 0.2  # measured: 1.08
    assert np.max(np.abs(ident.beta - truth)[:7] / np.abs(truth[:7])) < 0.02  # measured: 0.007


def test_the_command_refuses_a_poorly_excited_log_or_writes_it_with_a_warning(tmp_path, noisy):
    _write_csv(tmp_path / "short.csv", _head(noisy, 0.8))
    scaralab.save_robot(TRUE, tmp_path / "nominal.toml")
    out = tmp_path / "identified.toml"
    args = ["identify", str(tmp_path / "short.csv"), "--robot", str(tmp_path / "nominal.toml"), "--out", str(out)]
    runner = CliRunner()
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "poorly" in res.output and not out.exists(), res.output
    assert_clean_message(res.output, units=True)
    res = runner.invoke(app, [*args, "--allow-poorly-excited", "--report", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    assert out.is_file() and "warning:" in res.output and "poorly" in res.output
    assert "Warning:" in (tmp_path / "rep" / "report.md").read_text()


# ---- rounding on a physical bound -------------------------------------------------------------------------------
def _with_wrist_inertia(value: float) -> np.ndarray:
    """TRUE's base parameters with A3 moved so that the wrist's centroidal inertia comes out as ``value``."""
    beta = base_parameters(TRUE).copy()
    beta[2] += value - TRUE.links.wrist.inertia
    return beta


def test_a_rounding_level_negative_inertia_is_snapped_onto_its_bound():
    robot = identified_robot(TRUE, _with_wrist_inertia(-1.9e-11))
    assert robot.links.wrist.inertia == 0.0
    tol = BOUND_TOLERANCE * base_parameters(TRUE)[2]  # of the nominal A3 (0.028 kg·m²)
    assert identified_robot(TRUE, _with_wrist_inertia(-0.9 * tol)).links.wrist.inertia == 0.0
    text = _refusal(ParameterError, identified_robot, TRUE, _with_wrist_inertia(-100 * tol))
    assert "links.wrist.inertia" in text


def test_a_rounding_level_moving_mass_below_the_arm_is_snapped_onto_it():
    arm = sum(link.mass for link in TRUE.links.as_tuple())
    beta = base_parameters(TRUE).copy()
    beta[5] += arm - TRUE.z_axis.moving_mass - 1e-12 * beta[5]
    assert identified_robot(TRUE, beta).z_axis.moving_mass == pytest.approx(arm, rel=1e-15)


# ---- the loader's messages --------------------------------------------------------------------------------------
def _good(tmp_path, *, currents=False):
    path = tmp_path / ("cur.csv" if currents else "log.csv")
    _write_csv(path, _log(), current_kt=KT if currents else None)
    return path


def _edit(path, fn):
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")
    return path


def _load_refused(path) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a NumPy UserWarning (and its source path) would reach the user
        text = _refusal(ConfigFileError, load_drive_log, path, TRUE)
    assert text.count(str(path)) == 1, text
    return text


def test_a_non_finite_current_names_the_current_column_and_plain_numbers(tmp_path):
    path = _edit(
        _good(tmp_path, currents=True), lambda ls: ls[:5] + [",".join(ls[5].split(",")[:6] + ["nan"] * 3)] + ls[6:]
    )
    text = _load_refused(path)
    assert "current_elbow = nan A at t = 0.008 s (sample 4)" in text and "tau_" not in text


def test_samples_out_of_order_are_told_to_be_sorted(tmp_path):
    path = _edit(_good(tmp_path), lambda ls: ls[:10] + [ls[11], ls[10]] + ls[12:])
    text = _load_refused(path)
    assert "out of order" in text and "sort the log by t" in text and "resample" not in text
    assert "t = 0.018 s at sample 10 follows 0.02 s" in text
    dup = _edit(_good(tmp_path), lambda ls: ls[:10] + [ls[10]] + ls[10:])
    assert "duplicated" in _load_refused(dup)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("", "is empty"),
        ("\n\n", "is empty"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z,tau_shoulder,tau_elbow,tau_wrist,tau_z\n", "has a header but no samples"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z,tau_shoulder,tau_elbow,tau_wrist,tau_z\n\n", "has a header but no samples"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z,tau_shoulder,tau_elbow,tau_wrist,tau_z\n0,0,0,0,0,0,0,0,0\n", "16 samples"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z,tau_shoulder,tau_elbow,tau_wrist,tau_z\n0,0,0\n", "line 2: 3 value(s), "
         "but the header names 9 columns"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z,tau_shoulder,tau_elbow,tau_wrist,tau_z\n0,0,x,0,0,0,0,0,0\n", "line 2, "
         "column q_elbow: 'x' is not a number"),
        ("t,t,q_shoulder\n", "repeats the column t"),
        ("t;q_shoulder;q_elbow\n0;0;0\n", "separated by semicolons"),
        ('"t","q_shoulder","q_elbow","q_wrist"\n', "missing column(s) q_z"),
    ],
)  # fmt: skip
def test_empty_header_only_and_malformed_csv_give_one_clear_message(tmp_path, content, words):
    path = tmp_path / "log.csv"
    path.write_text(content)
    text = _load_refused(path)
    assert words in text and "values per row" not in text and "column names" not in text


def test_other_columns_are_ignored_even_when_they_are_not_numbers(tmp_path):
    path = _edit(_good(tmp_path), lambda ls: [ls[0] + ",note"] + [line + ",ok" for line in ls[1:]])
    np.testing.assert_allclose(load_drive_log(path, TRUE).q, _log().q, rtol=1e-15)


@pytest.mark.parametrize(
    ("name", "raw", "words"),
    [
        ("log.csv", b"\xff\xfe\x00t,q", "is not UTF-8 text"),
        ("log.npz", b"PK\x03\x04 not a zip", "not a scaralab result"),
        ("log.parquet", b"PAR1 not parquet", "is not a Parquet table"),
        ("log.txt", b"t,q", "unknown log type .txt"),
    ],
)
def test_unreadable_files_are_refused_by_name(tmp_path, name, raw, words):
    path = tmp_path / name
    path.write_bytes(raw)
    assert words in _load_refused(path)
    assert "is a folder" in _load_refused(tmp_path)


# ---- the command's error paths ----------------------------------------------------------------------------------
def _cases(tmp):
    """(log, extra arguments, words the message must hold) for each refusal of ``scaralab identify``."""
    good = _good(tmp)
    cur = _good(tmp, currents=True)
    log = _log()
    _write_csv(tmp / "deg.csv", DriveLog(log.t, log.q * DEG, log.tau))
    _write_csv(tmp / "mm.csv", DriveLog(log.t, log.q * [1, 1, 1, 1000], log.tau))
    (tmp / "header.csv").write_text(good.read_text().splitlines()[0] + "\n")
    (tmp / "empty.csv").write_text("")
    (tmp / "nan.csv").write_text(cur.read_text().replace("\n0.01,", "\nnan,", 1))
    lines = good.read_text().splitlines()
    (tmp / "order.csv").write_text("\n".join(lines[:10] + [lines[11], lines[10]] + lines[12:]) + "\n")
    (tmp / "torn.csv").write_text("\n".join(lines[:20] + [lines[20][:5]] + lines[21:]) + "\n")
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = lines[0].split(",")
    cols = {n: np.zeros(40) for n in names}
    pq.write_table(pa.table({**cols, "q_elbow": ["x"] * 40}), tmp / "strings.parquet")
    pq.write_table(pa.table({n: np.arange(3.0) for n in names}), tmp / "short.parquet")
    return [
        (tmp / "deg.csv", [], ["q_shoulder = ", " rad at t = ", "[-3.3, 3.3] rad", "degrees"]),
        (tmp / "mm.csv", [], ["q_z = ", "[0, 0.35] m", "millimetres"]),
        (tmp / "header.csv", [], ["has a header but no samples"]),
        (tmp / "empty.csv", [], ["is empty"]),
        (tmp / "nan.csv", [], ["t = nan s at sample 5"]),
        (tmp / "order.csv", [], ["sort the log by t"]),
        (tmp / "torn.csv", [], ["line 21: 1 value(s), but the header names 9 columns"]),
        (tmp / "missing.csv", [], ["no such file"]),
        (good, ["--period", "0.0123"], ["period = 0.0123 s is not a whole number of samples"]),
        (good, ["--period", "-1"], ["period = -1 s: must be a finite time > 0"]),
        (good, ["--period", "50"], ["period = 50 s is longer than the log after skip (5 s)"]),
        (good, ["--skip", "9"], ["skip = 9 s: must lie in [0, 5) s"]),
        (good, ["--cutoff-hz", "400"], ["cutoff_hz = 400 Hz: must lie in (0, 250) Hz"]),
        (cur, ["--robot", "bare"], ["robot.drives", "no drives"]),
        (good, ["--validate", str(tmp / "deg.csv")], ["deg.csv: 3 problems:", "degrees"]),
        (good, ["--validate", str(tmp / "empty.csv")], ["empty.csv: is empty"]),
        (tmp / "strings.parquet", [], ["column q_elbow: holds string, not numbers"]),
        (tmp / "short.parquet", [], ["t: holds 3 samples: a log needs at least 16 samples"]),
    ]


def test_every_refusal_of_the_command_is_a_clean_message(tmp_path):
    scaralab.save_robot(TRUE, tmp_path / "nominal.toml")
    bare = scaralab.replace(TRUE, drives=None)
    scaralab.save_robot(bare, tmp_path / "bare.toml")
    runner = CliRunner()
    for path, extra, words in _cases(tmp_path):
        robot = ["--robot", str(tmp_path / ("bare.toml" if "bare" in extra else "nominal.toml"))]
        extra = [e for e in extra if e not in ("--robot", "bare")]
        out = tmp_path / "identified.toml"
        res = runner.invoke(app, ["identify", str(path), *robot, "--out", str(out), *extra])
        assert res.exit_code == 2, (path.name, extra, res.output)
        assert isinstance(res.exception, SystemExit), (path.name, res.exception)
        text = res.output
        assert_clean_message(text, units=True)
        assert text.count(str(path)) <= 1, text
        for w in words:
            assert w in text, (path.name, extra, w, text)
        assert not out.exists()


def test_the_message_rules_catch_what_they_are_for():
    # the helper itself: each rule fails on the message issue 23 quotes, and passes the corrected one
    bad = [
        "log.csv: log.csv: q_elbow: is np.float64(nan) at t = np.float64(12.345) s",
        "log.csv: q_elbow: is np.float64(nan) at t = 12.345 s",
        "log.csv: log.csv: q_elbow is nan",
        "/x/site-packages/numpy/lib/_npyio_impl.py:1397: UserWarning: loadtxt: input contained no data",
        'File "/work/src/scaralab/io/drive_log.py", line 3',
        "skip = 9: must lie in [0, 5)",
        "q = array([1., 2.])",
    ]
    for text in bad:
        with pytest.raises(AssertionError):
            assert_clean_message(text, units=True)
    assert_clean_message("log.csv: current_elbow = nan A at t = 12.345 s (sample 5): must be finite", units=True)
    assert_clean_message("log.csv: d(q_z)/dt = 175 m/s at t = 1 s: beyond the speed limit 0.5 m/s", units=True)
    assert issubclass(PoorlyExcitedError, ParameterError) and issubclass(PoorlyExcitedError, ScaralabError)


# ---- short logs of a real excitation: the conditioning criterion ----------------------------------------------------
@pytest.fixture(scope="module")
def paper_excitation_head():
    """The first 3 s of the paper robot's excitation (tests/data/paper_excitation.toml, written by ``scaralab excite
    paper --periods 3``: 5 harmonics of 0.1 Hz) run in closed loop with realistic sensors and a 20 % wrong model,
    logged with 0.05 A of current noise (as docs/identification.md measured it), and that nominal robot."""
    import dataclasses
    from pathlib import Path

    from test_identification import wrong_model

    from scaralab.identification import log_from_result
    from scaralab.io import load_scenario

    sc = load_scenario(Path(__file__).parent / "data" / "paper_excitation.toml")
    wrong = wrong_model(sc.robot, 0.2)
    res = scaralab.simulate(dataclasses.replace(sc, nominal=wrong, duration=3.0))
    return sc.robot, wrong, log_from_result(res, wrong, current_noise=0.05, rng=np.random.default_rng(0))


def _first(log, seconds):
    n = int(round(seconds / log.dt))
    return DriveLog(log.t[:n], log.q[:n], log.tau[:n], name=f"first {seconds} s")


def test_the_first_2_s_of_an_excitation_are_refused_by_their_conditioning_and_3_s_accepted(paper_excitation_head):
    from scaralab.identification.estimate import POORLY_CONDITIONED

    true, wrong, log = paper_excitation_head
    truth = base_parameters(true)
    two = _first(log, 2.0)
    # every relative std passes (measured 0.36 at most, fv_z): the old criterion alone accepted this log
    allowed = identify(two, wrong, allow_poorly_excited=True)
    assert np.max(allowed.relative_std) < POORLY_EXCITED and allowed.condition > POORLY_CONDITIONED  # measured 24.2
    assert np.max(np.abs(allowed.beta - truth)[:7] / np.abs(truth[:7])) > 0.1  # and it is 23 % off (m_z)
    # written only when asked for, with the refusal's reason as its warning (the refusal itself, the same text, is
    # the 0.8 s log's test above: each identify of these logs takes seconds, its constrained estimate)
    assert len(allowed.warnings) == 1
    text = allowed.warnings[0]
    assert_clean_message(text, units=True)
    assert "condition number 24.18" in text and f"exceeds {POORLY_CONDITIONED:g}" in text and "period" in text
    three = identify(_first(log, 3.0), wrong)  # 3 s: conditioned (6.07) and right (0.5 % at most)
    assert three.condition < POORLY_CONDITIONED and three.warnings == ()
    assert np.max(np.abs(three.beta - truth)[:7] / np.abs(truth[:7])) < 0.02
