"""Sweeps: the file format and its errors, the design, bit-identity with single runs, resume, Dask, rerun, CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

import scaralab
from scaralab.analysis import AXIS_METRIC_FIELDS, run_metrics
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.io import load_scenario
from scaralab.io.scenario_file import scenario_from_dict
from scaralab.model.records import JOINT_NAMES, Robot
from scaralab.sim import SimulationDiverged, simulate
from scaralab.sweeps import SweepFolderError, design, load_sweep, rerun, sample_seed, sweep, sweep_from_dict
from scaralab.sweeps.apply import ScenarioFactory, replace_path
from scaralab.sweeps.runner import metric_columns
from scaralab.sweeps.store import chunk_path

# A short computed-torque scenario (ideal current loop: the cheapest plant model) and a short full cascade
# (simulated current loops, friction, encoder quantisation), so that both compiled plant families are covered.
CT_SCENARIO = """
name = "ct-short"
duration = 0.2
[robot]
preset = "paper"
[trajectory]
kind = "joint"
start = [0.0, 0.0, 0.0, 0.1]
end = [20.0, -10.0, 5.0, 0.1]
angle_unit = "deg"
move_time = 0.15
[servo]
law = "computed_torque"
current_loop_ratio = 1
ideal_current_loop = true
[conditions]
ideal_sensors = true
friction = false
substeps = 2
"""

CASCADE_SCENARIO = """
name = "cascade-short"
duration = 0.15
[robot]
preset = "paper"
[trajectory]
kind = "joint"
start = [0.0, 0.0, 0.0, 0.1]
end = [10.0, 0.0, 0.0, 0.1]
angle_unit = "deg"
move_time = 0.1
[servo]
law = "decoupled_feedforward"
current_loop_ratio = 4
[conditions]
friction = true
"""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def _sweep_file(tmp_path: Path, body: str, scenario: str = CT_SCENARIO) -> Path:
    _write(tmp_path, "base.toml", scenario)
    return _write(tmp_path, "sweep.toml", 'scenario = "base.toml"\n' + textwrap.dedent(body))


MASS_SWEEP = """
samples = 3
seed = 5
chunk_size = 2
[parameters."robot.links.elbow.mass"]
distribution = "uniform"
low = 4.5
high = 6.5
[parameters."payload.mass"]
distribution = "lognormal"
median = 0.1
sigma = 0.3
[parameters."mismatch.random_spread"]
values = [0.0, 0.1]
"""


def _same_table(a, b) -> bool:
    """Equal schemas and equal columns, value by value (NaN equal to NaN; floats to the last bit)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = (t.column(name).to_numpy(zero_copy_only=False) for t in (a, b))
        if x.dtype.kind == "f":
            if not np.array_equal(x, y, equal_nan=True):
                return False
        elif list(x) != list(y):
            return False
    return True


def _row_metrics(table, i: int, prefix: str = "") -> np.ndarray:
    return np.array([table.column(c)[i].as_py() for c in metric_columns(prefix)], dtype=float)


def _single_metrics(scenario, spec) -> np.ndarray:
    m = run_metrics(
        simulate(scenario), settle_counts=spec.settle_counts, settle_hold=spec.settle_hold, end_window=spec.end_window
    )
    axes = [getattr(m.axes[a], f) for f in AXIS_METRIC_FIELDS for a in JOINT_NAMES]
    return np.array(axes + [m.tool_peak_error_um, m.tool_rms_error_um], dtype=float)


# ------------------------------------------------------------------------------------------ the file and errors


@pytest.mark.parametrize(
    "body, key",
    [
        ('samples = -3\n[parameters."payload.mass"]\nvalues = [0.1]', "samples"),
        ('samples = 1.5\n[parameters."payload.mass"]\nvalues = [0.1]', "samples"),
        ('[parameters."robot.links.elbow.mas"]\nvalues = [5.0]', "'mas' is not a key of robot.links.elbow"),
        ('[parameters."robots.links.elbow.mass"]\nvalues = [5.0]', "'robots' is not a known root"),
        ('[parameters."servo.cascade.elbow.speed_pp"]\nvalues = [1.0]', "speed_pp"),
        ('[parameters."conditions.disturbance.knee.step"]\nvalues = [1.0]', "'knee' is not a key"),
        ('[parameters."robot.links.elbow"]\nvalues = [5.0]', "is a table"),
        ('[parameters."payload.mass"]\ndistribution = "gaussian"\nmean = 1\nstd = 1', "distribution"),
        ('[parameters."payload.mass"]\ndistribution = "uniform"\nlow = 2\nhigh = 1', "high"),
        ('[parameters."payload.mass"]\ndistribution = "normal"\nmean = 1', "std"),
        ('[parameters."payload.mass"]\ndistribution = "lognormal"\nmedian = -1\nsigma = 1', "median"),
        ('[parameters."payload.mass"]\ndistribution = "uniform"\nlow = 0\nhigh = 1\nmean = 3', "mean"),
        ('[parameters."payload.mass"]\ndistribution = "choice"\nvalues = [1, 2]\nweights = [1]', "weights"),
        ('[parameters."payload.mass"]\nvalues = []', "values"),
        ('[parameters."payload.mass"]\nvalues = [true, 0]', "mixes boolean and number"),
        ('[parameters."servo.law"]\ndistribution = "choice"\nvalues = ["independent", 1]', "mixes number and string"),
        ('sample = 3\n[parameters."payload.mass"]\nvalues = [0.1]', "sample"),
        ('design = "sobol"', "design"),
        ('[parameters."servo.law"]\nvalues = ["fuzzy"]', "servo.law"),
        ('[baseline]\n"servo.kindd" = "independent"', "kindd"),
        ('[parameters."payload.mass"]\nvalues = [0.1]\n[baseline]\n"payload.mass" = 0.2', "also a swept parameter"),
    ],
)
def test_a_bad_sweep_file_names_the_key(tmp_path, body, key):
    path = _sweep_file(tmp_path, body)
    with pytest.raises(ConfigFileError) as err:
        spec = load_sweep(path)
        ScenarioFactory(spec)  # path checks against the scenario
    assert key in str(err.value) or key in str(err.value.__cause__ or "")


def test_a_bad_parameter_path_is_reported_before_anything_runs(tmp_path):
    _sweep_file(tmp_path, "")
    spec = sweep_from_dict(
        {"scenario": "base.toml", "parameters": {"robot.links.elbow.mas": {"values": [5.0]}}}, base=tmp_path
    )
    with pytest.raises(ParameterError, match=r"known: com, inertia, length, mass"):
        sweep(spec, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_missing_scenario_is_named(tmp_path):
    path = _write(tmp_path, "sweep.toml", 'scenario = "nope.toml"\n')
    with pytest.raises(ConfigFileError, match=r"scenario.*nope.toml.*no such file"):
        load_sweep(path)


# ---------------------------------------------------------------------------------------------------- the design


def test_design_crosses_grids_and_draws_random_parameters_per_grid_point(tmp_path):
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 4
            seed = 3
            [parameters."mismatch.random_spread"]
            values = [0.0, 0.1]
            [parameters."servo.law"]
            values = ["computed_torque", "independent", "decoupled_feedforward"]
            [parameters."payload.mass"]
            distribution = "uniform"
            low = 0.1
            high = 0.2
            """,
        )
    )
    plan = design(spec)
    assert spec.total == 2 * 3 * 4 == len(plan.ids)
    spread, kind, mass = (plan.values[k] for k in ("mismatch.random_spread", "servo.law", "payload.mass"))
    # id = g·samples + s, the last grid fastest
    assert spread[:12] == [0.0] * 12 and spread[12:] == [0.1] * 12
    assert kind[:4] == ["computed_torque"] * 4 and kind[4:8] == ["independent"] * 4
    assert all(0.1 <= m <= 0.2 for m in mass)
    assert len(set(mass)) == 24  # fresh draws at every grid point
    assert list(plan.seeds) == [sample_seed(3, i) for i in range(24)]
    np.testing.assert_array_equal(design(spec).seeds, plan.seeds)  # a pure function of the file
    assert design(spec).values == plan.values


def test_sample_seed_is_documented_seedsequence_word():
    assert sample_seed(7, 12) == int(np.random.SeedSequence([7, 12]).generate_state(1)[0])
    assert sample_seed(7, 12) != sample_seed(7, 13) != sample_seed(8, 12)


@given(st.integers(0, 2**31), st.integers(2, 60))
def test_latin_hypercube_puts_one_sample_in_every_stratum(seed, n):
    spec = sweep_from_dict(
        {
            "scenario": "base.toml",
            "samples": n,
            "seed": seed,
            "design": "lhs",
            "parameters": {
                "payload.mass": {"distribution": "uniform", "low": 0.0, "high": 1.0},
                "payload.offset": {"distribution": "uniform", "low": 2.0, "high": 4.0},
            },
        },
        base=_lhs_base(),
    )
    plan = design(spec)
    for path, lo, hi in (("payload.mass", 0.0, 1.0), ("payload.offset", 2.0, 4.0)):
        u = (np.asarray(plan.values[path]) - lo) / (hi - lo)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))


_LHS_DIR: list[Path] = []


def _lhs_base() -> Path:
    if not _LHS_DIR:
        import tempfile

        d = Path(tempfile.mkdtemp(prefix="scaralab-lhs-"))
        _write(d, "base.toml", CT_SCENARIO)
        _LHS_DIR.append(d)
    return _LHS_DIR[0]


def test_distributions_map_quantiles_through_their_inverse_cdf(tmp_path):
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 4000
            seed = 1
            [parameters."payload.mass"]
            distribution = "normal"
            mean = 0.5
            std = 0.1
            [parameters."payload.offset"]
            distribution = "lognormal"
            median = 0.2
            sigma = 0.3
            [parameters."payload.inertia"]
            distribution = "choice"
            values = [0.0, 1.0, 2.0]
            weights = [1, 0, 3]
            """,
        )
    )
    plan = design(spec)
    m = np.asarray(plan.values["payload.mass"])
    assert abs(m.mean() - 0.5) < 0.01 and abs(m.std() - 0.1) < 0.01
    o = np.asarray(plan.values["payload.offset"])
    assert abs(np.median(o) - 0.2) < 0.01 and abs(np.log(o).std() - 0.3) < 0.02
    c = np.asarray(plan.values["payload.inertia"])
    assert not np.any(c == 1.0) and abs((c == 2.0).mean() - 0.75) < 0.03


# ------------------------------------------------------------------------------------- scenarios of the samples


def test_replace_path_equals_the_record_read_with_the_value_written_in(robot):
    from scaralab.model import paper_robot

    r = paper_robot()
    d = r.to_dict()
    d["links"]["elbow"]["mass"] = 4.75
    d["drives"]["wrist"]["friction"]["coulomb"] = 0.125
    changed = replace_path(
        replace_path(r, ["links", "elbow", "mass"], 4.75), ["drives", "wrist", "friction", "coulomb"], 0.125
    )
    assert changed == Robot.from_dict(d)
    with pytest.raises(ParameterError, match=r"links\.elbow\.mass"):
        replace_path(r, ["links", "elbow", "mass"], -1.0)


def test_the_fast_path_builds_the_scenario_the_file_would(tmp_path):
    spec = load_sweep(_sweep_file(tmp_path, MASS_SWEEP))
    factory = ScenarioFactory(spec)
    plan = design(spec)
    assert factory.fast(plan.row(0)) and not factory.fast({"servo.law": "independent"})
    for i in (0, 5):
        fast, _ = factory.build(plan.row(i), seed=int(plan.seeds[i]))
        slow = scenario_from_dict(factory.data(plan.row(i), seed=int(plan.seeds[i])), base=factory.base_dir)
        assert fast.robot == slow.robot
        assert fast.servo == slow.servo and fast.conditions == slow.conditions and fast.mismatch == slow.mismatch
        assert fast.seed == slow.seed and fast.run_duration() == slow.run_duration()
        t = np.linspace(0, 0.2, 9)
        np.testing.assert_array_equal(fast.trajectory.sample(t).q, slow.trajectory.sample(t).q)


# ------------------------------------------------------------------------------- bit-identity with single runs


def _check_rows_equal_single_runs(spec, result, rows):
    factory = ScenarioFactory(spec)
    plan = design(spec)
    for i in rows:
        data = factory.data(plan.row(i), seed=int(plan.seeds[i]))
        single = _single_metrics(scenario_from_dict(data, base=factory.base_dir), spec)
        np.testing.assert_array_equal(_row_metrics(result.table, i), single)  # to the last bit (NaN = NaN)
        if spec.baseline:
            data = factory.data({**plan.row(i), **spec.baseline}, seed=int(plan.seeds[i]))
            base = _single_metrics(scenario_from_dict(data, base=factory.base_dir), spec)
            np.testing.assert_array_equal(_row_metrics(result.table, i, "baseline."), base)


def test_sample_equals_single_simulate(tmp_path):
    spec = load_sweep(_sweep_file(tmp_path, MASS_SWEEP))
    result = sweep(spec)
    assert result.table.num_rows == 6 and set(result.column("status")) == {"ok"}
    assert list(result.column("seed")) == [sample_seed(5, i) for i in range(6)]
    _check_rows_equal_single_runs(spec, result, range(6))


def test_a_sweep_over_safety_settings_gives_each_run_its_single_simulate_bits_and_events(tmp_path):
    """Safety functions in a sweep (the batched safety variant): the velocity limit trips in one grid point and not
    in the other; metrics and the first event equal those of ``simulate`` on the same scenario. The cascade with the
    decoupling feedforward (it reads the reference's velocity and acceleration, which the safety functions
    overwrite with the ramp each axis follows, as computed torque does): the cascade's safety loop variant is one
    the suite compiles anyway (the shipped drive-safety scenario); a computed-torque safety loop would be compiled
    for this test alone."""
    scenario = CT_SCENARIO.replace('law = "computed_torque"', 'law = "decoupled_feedforward"')
    assert scenario != CT_SCENARIO
    scenario += "[safety.shoulder]\nvelocity_limit = 100.0\n"
    body = """
    [parameters."safety.shoulder.velocity_limit"]
    values = [1.0, 100.0]
    """
    spec = load_sweep(_sweep_file(tmp_path, body, scenario))
    result = sweep(spec)
    _check_rows_equal_single_runs(spec, result, range(2))
    assert list(result.column("first_event")) == ["velocity_limit", ""]
    assert list(result.column("first_event_axis")) == ["shoulder", ""]
    factory = ScenarioFactory(spec)
    plan = design(spec)
    single = simulate(scenario_from_dict(factory.data(plan.row(0), seed=int(plan.seeds[0])), base=factory.base_dir))
    safety = [e for e in single.events if e.kind != "current_limit"]
    assert result.column("first_event_time_s")[0] == safety[0].time
    assert list(result.column("safety_events")) == [len(safety), 0]


def test_runs_of_different_lengths_references_and_loop_settings_in_one_batch(tmp_path):
    """Durations, move times, delays, substeps and disturbances that differ between the runs of one chunk (padded
    references, per-run loop scalars, own disturbance signals): still each run's single-simulate bits."""
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 1
            chunk_size = 16
            [parameters."duration"]
            values = [0.15, 0.2]
            [parameters."trajectory.move_time"]
            values = [0.1, 0.12]
            [parameters."conditions.delay_samples"]
            values = [0, 1]
            [parameters."conditions.substeps"]
            values = [1, 3]
            [parameters."conditions.disturbance.elbow.noise_std"]
            values = [0.0, 0.05]
            """,
        )
    )
    result = sweep(spec)
    assert spec.total == 32 and set(result.column("status")) == {"ok"}
    _check_rows_equal_single_runs(spec, result, range(32))


def test_runs_of_two_plant_models_in_one_chunk(tmp_path):
    """Samples on the ideal current loop, their baselines on simulated windings with friction: two compiled batches
    in one chunk, each row still equal to its single runs."""
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 3
            [parameters."robot.links.elbow.mass"]
            distribution = "uniform"
            low = 5.0
            high = 6.0
            [baseline]
            "servo.ideal_current_loop" = false
            "servo.current_loop_ratio" = 4
            "conditions.friction" = true
            """,
        )
    )
    from scaralab.sweeps.runner import prepare_chunk

    factory = ScenarioFactory(spec)
    chunk = prepare_chunk(spec, factory, design(spec), range(3))
    assert sorted(m for m, _ in chunk.batches) == [0, 11]  # MODEL_IDEAL and MODEL_SIMULATED_FRICTION + MODEL_LUGRE
    result = sweep(spec)
    _check_rows_equal_single_runs(spec, result, range(3))


def test_full_cascade_with_baseline_equals_single_simulate(tmp_path):
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 2
            seed = 2
            [parameters."robot.drives.shoulder.friction.coulomb"]
            distribution = "uniform"
            low = 0.1
            high = 0.5
            [parameters."mismatch.random_spread"]
            values = [0.1]
            [baseline]
            "servo.law" = "independent"
            """,
            scenario=CASCADE_SCENARIO,
        )
    )
    result = sweep(spec)
    _check_rows_equal_single_runs(spec, result, range(2))
    ratio = result.column("decoupling_ratio.shoulder")
    np.testing.assert_array_equal(
        ratio, result.column("baseline.peak_error_rad.shoulder") / result.column("peak_error_rad.shoulder")
    )


def test_a_diverging_or_invalid_sample_is_recorded_not_fatal(tmp_path):
    spec = load_sweep(
        _sweep_file(
            tmp_path,
            """
            samples = 1
            [parameters."robot.limits.elbow.velocity"]
            values = [6.0, 0.05]             # a runaway limit (20 × the velocity limit) below the move's speed
            [parameters."robot.links.wrist.mass"]
            values = [1.37, -1.0]
            """,
        )
    )
    result = sweep(spec)
    status = list(result.column("status"))
    assert status == ["ok", "invalid", "diverged", "invalid"]
    msg = result.column("message")
    assert "links.wrist.mass" in msg[1] and "-1.0" in msg[1]
    factory = ScenarioFactory(spec)
    plan = design(spec)
    with pytest.raises(SimulationDiverged) as err:
        simulate(factory.scenario(plan.row(2), seed=int(plan.seeds[2])))
    assert msg[2] == str(err.value)
    assert result.column("diverged_axis")[2] == err.value.result.events[-1].axis
    assert math.isclose(result.column("diverged_time_s")[2], err.value.result.events[-1].time)
    assert np.all(np.isnan(_row_metrics(result.table, 2)))
    assert result.summary["status"] == {"ok": 1, "diverged": 1, "invalid": 2}


# ----------------------------------------------------------------------------------- files, resume, nothing lost


def test_outputs_and_refusals(tmp_path):
    spec = load_sweep(_sweep_file(tmp_path, MASS_SWEEP))
    out = tmp_path / "out"
    result = sweep(spec, out, csv=True)
    table = pq.read_table(out / "samples.parquet")
    assert _same_table(table, result.table)
    assert [c for c in table.column_names[:6]] == [
        "sample",
        "seed",
        "robot.links.elbow.mass",
        "payload.mass",
        "mismatch.random_spread",
        "status",
    ]
    assert "peak_error_rad.elbow" in table.column_names and "tool_peak_error_um" in table.column_names
    import csv

    with open(out / "samples.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == table.column_names and len(rows) == 7
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"]["ok"] == 6
    stats = summary["statistics"]["peak_error_um.elbow"]
    col = result.column("peak_error_um.elbow")
    assert stats["worst"] == col.max() and stats["worst_sample"] == int(np.argmax(col))
    assert math.isclose(stats["p50"], float(np.percentile(col, 50)))
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["peak_error_um.png", "tool_error_vs_parameters.png"]
    assert [w["sample"] for w in summary["worst"]] == list(np.argsort(-result.column("tool_peak_error_um")))
    with pytest.raises(SweepFolderError, match="--resume"):
        sweep(spec, out)


def test_resume_after_an_interruption_gives_the_uninterrupted_table(tmp_path):
    path = _sweep_file(tmp_path, MASS_SWEEP)
    spec = load_sweep(path)
    whole = sweep(spec, tmp_path / "whole", figures=False)

    class Stop(Exception):
        pass

    def interrupt(done, total, ran, elapsed):
        if ran >= 2:  # after the first chunk is written
            raise Stop

    out = tmp_path / "cut"
    with pytest.raises(Stop):
        sweep(spec, out, progress=interrupt, figures=False)
    assert chunk_path(out, 0).exists() and not chunk_path(out, 2).exists()
    first = chunk_path(out, 0).read_bytes()
    # a crash mid-write leaves a temporary file and perhaps a damaged chunk: neither counts as done
    (out / "chunks" / ".chunk-000001.parquet.123.part").write_bytes(b"partial")
    chunk_path(out, 1).write_bytes(b"not a parquet file")
    resumed = sweep(spec, out, resume=True, figures=False)
    assert resumed.ran == 4  # chunks 1 and 2 only
    assert chunk_path(out, 0).read_bytes() == first
    assert _same_table(resumed.table, whole.table)
    assert _same_table(pq.read_table(out / "samples.parquet"), whole.table)


def test_resume_with_a_changed_sweep_or_scenario_is_refused(tmp_path):
    path = _sweep_file(tmp_path, MASS_SWEEP)
    out = tmp_path / "out"
    sweep(load_sweep(path), out, figures=False)
    path.write_text(path.read_text().replace("samples = 3", "samples = 4").replace("high = 6.5", "high = 7.0"))
    with pytest.raises(SweepFolderError) as err:
        sweep(load_sweep(path), out, resume=True)
    text = str(err.value)
    assert "samples: 3 → 4" in text and 'parameters."robot.links.elbow.mass".high: 6.5 → 7.0' in text
    path.write_text(path.read_text().replace("samples = 4", "samples = 3").replace("high = 7.0", "high = 6.5"))
    base = tmp_path / "base.toml"
    base.write_text(base.read_text().replace("move_time = 0.15", "move_time = 0.12"))
    with pytest.raises(SweepFolderError, match=r"base scenario: trajectory\.move_time: 0\.15 → 0\.12"):
        sweep(load_sweep(path), out, resume=True)
    # the scheduler is not part of what a resume compares
    base.write_text(base.read_text().replace("move_time = 0.12", "move_time = 0.15"))
    spec = dataclasses.replace(load_sweep(path), raw={**load_sweep(path).raw, "scheduler": "tcp://nowhere:1"})
    assert spec.hash == load_sweep(path).hash


def test_a_changed_robot_file_is_refused_and_foreign_folders_are_left_alone(tmp_path, monkeypatch):
    from scaralab.io import save_robot
    from scaralab.model import paper_robot

    save_robot(paper_robot(), tmp_path / "robot.toml")
    scenario = CT_SCENARIO.replace('preset = "paper"', 'file = "robot.toml"')
    path = _sweep_file(tmp_path, MASS_SWEEP, scenario=scenario)
    out = tmp_path / "out"
    sweep(load_sweep(path), out, figures=False)
    # rerun works from any working directory (the manifest holds absolute paths)
    monkeypatch.chdir(tmp_path / "out")
    assert rerun(out, 1).scenario_file.exists()
    robot = (tmp_path / "robot.toml").read_text()
    (tmp_path / "robot.toml").write_text(robot.replace("mass = 6.32", "mass = 6.4"))
    with pytest.raises(SweepFolderError, match=r"scenario file: robot\.toml"):
        sweep(load_sweep(path), out, resume=True)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    for resume in (False, True):
        with pytest.raises(SweepFolderError, match="not empty and holds no sweep"):
            sweep(load_sweep(path), foreign, resume=resume)
    assert (foreign / "notes.txt").read_text() == "keep me"


def test_the_worst_decoupling_ratio_is_the_smallest(tmp_path):
    from scaralab.sweeps.summary import _stats

    st = _stats(np.array([5.0, 2.0, 9.0]), np.array([10, 11, 12]), "min")
    assert st["worst"] == 2.0 and st["worst_sample"] == 11
    st = _stats(np.array([-5.0, 2.0, 4.0]), np.array([10, 11, 12]), "abs")
    assert st["worst"] == -5.0 and st["worst_sample"] == 10


def test_kill_9_mid_sweep_then_resume(tmp_path):
    """A sweep process killed with SIGKILL loses no finished chunk; the resume completes the same table."""
    import os
    import signal
    import subprocess
    import sys
    import time

    body = MASS_SWEEP.replace("samples = 3", "samples = 40").replace("chunk_size = 2", "chunk_size = 8")
    path = _sweep_file(tmp_path, body)
    out = tmp_path / "out"
    code = f"import scaralab; scaralab.sweep({str(path)!r}, {str(out)!r}, figures=False)"
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 300
        while not chunk_path(out, 1).exists():
            assert proc.poll() is None, "the sweep process ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert not (out / "samples.parquet").exists()
    resumed = sweep(load_sweep(path), out, resume=True, figures=False)
    assert resumed.ran < 80
    whole = sweep(load_sweep(path), figures=False)
    assert _same_table(resumed.table, whole.table)


# ------------------------------------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def dask_cluster():
    """One local Dask cluster (two worker processes) for the module's Dask tests: its start-up and the workers'
    first import of scaralab are paid once. The lost-worker test kills one of its workers; the cluster's nanny
    starts a new one."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster


def test_dask_local_cluster_gives_the_local_table(tmp_path, dask_cluster):
    spec = load_sweep(_sweep_file(tmp_path, MASS_SWEEP))
    local = sweep(spec, figures=False)
    remote = sweep(spec, tmp_path / "dask", scheduler=dask_cluster.scheduler_address, figures=False)
    assert _same_table(remote.table, local.table)
    assert remote.ran == spec.total


def test_dask_a_lost_worker_loses_no_chunk(tmp_path, dask_cluster):
    """A worker killed with SIGKILL mid-sweep: the scheduler runs its tasks elsewhere; the table is complete and
    equals the local one."""
    import os
    import signal

    import distributed

    body = MASS_SWEEP.replace("samples = 3", "samples = 12")
    spec = load_sweep(_sweep_file(tmp_path, body))
    local = sweep(spec, figures=False)
    killed = []
    with distributed.Client(dask_cluster) as client:

        def kill_one(done, total, ran, elapsed):
            if ran and not killed:
                pid = next(iter(client.run(os.getpid).values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        remote = sweep(spec, tmp_path / "dask", scheduler=client, progress=kill_one, figures=False)
    assert killed
    assert _same_table(remote.table, local.table)


# ---------------------------------------------------------------------------------------------- rerun and CLI


def test_rerun_writes_a_scenario_that_simulates_to_the_row(tmp_path):
    spec = load_sweep(_sweep_file(tmp_path, MASS_SWEEP))
    out = tmp_path / "out"
    result = sweep(spec, out, figures=False)
    r = rerun(out, 4)
    assert r.scenario_file.name == "scenario.toml" and r.result_file.exists()
    again = load_scenario(r.scenario_file)  # self-contained: loads from its own folder
    np.testing.assert_array_equal(_single_metrics(again, spec), _row_metrics(result.table, 4))
    loaded = scaralab.load_result(r.result_file)
    np.testing.assert_array_equal(loaded.q, simulate(again).q)
    with pytest.raises(ValueError, match="sample = 99"):
        rerun(out, 99)


def test_cli_sweep_and_rerun(tmp_path):
    from scaralab.cli.app import app

    runner = CliRunner()
    path = _sweep_file(tmp_path, MASS_SWEEP)
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out), "--workers", "2", "--no-figures"])
    assert res.exit_code == 0, res.output
    assert "6 samples: 6 ok, 0 diverged, 0 invalid" in res.output
    assert (out / "samples.parquet").exists()
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out)])
    assert res.exit_code == 2 and "--resume" in res.output
    res = runner.invoke(app, ["sweep", "rerun", str(out), "3"])
    assert res.exit_code == 0, res.output
    assert (out / "rerun" / "sample-3" / "result.npz").exists()
    bad = _write(tmp_path, "bad.toml", 'scenario = "base.toml"\nsamples = -1\n')
    res = runner.invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "bad")])
    assert res.exit_code == 2 and "samples = -1" in res.output


def test_the_benchmark_sweep_file_loads():
    root = Path(__file__).resolve().parents[1]
    for f in (root / "benchmarks/sweeps/ct_ideal_mass.toml", root / "examples/sweeps/decoupling_robustness.toml"):
        spec = load_sweep(f)
        ScenarioFactory(spec)
    assert load_sweep(root / "benchmarks/sweeps/ct_ideal_mass.toml").total == 10000


def test_compiled_loops_are_named_by_every_source_they_are_built_of():
    """numba's disk cache checks only the file of the cached function: the simulator's loop variants and the sweeps'
    batch loops carry a digest of the other files they call (the safety kernels; for a batch loop the engine and the
    metrics kernel too) in their cache names, so an edit of one of them never leaves a stale compiled loop in use
    (it did after the power-off change of issue 23: a sweep's safety runs differed from simulate's)."""
    from scaralab.analysis import metrics_kernel
    from scaralab.control.laws import get_law
    from scaralab.control.laws.base import source_digest
    from scaralab.sim import engine, safety_kernels
    from scaralab.sweeps import kernel

    law = get_law("independent").compiled_key
    loop = engine._variant(True, law)
    digest = source_digest(engine.__file__, safety_kernels.__file__)
    assert digest in loop.py_func.__qualname__
    batch = kernel.compiled_batch(engine.MODEL_SAFETY, law)
    assert (
        source_digest(engine.__file__, safety_kernels.__file__, metrics_kernel.__file__) in batch.py_func.__qualname__
    )
