"""Station files, transfer sequences and the ``scaralab plan`` command."""

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab import ConfigFileError, forward_kinematics, paper_robot
from scaralab.cli.app import app
from scaralab.io.stations_file import load_stations
from scaralab.trajectory import (
    PlanningError,
    Station,
    StationKind,
    StationMap,
    UnreachableStationError,
    WaferGrip,
    blade_acceleration,
    parse_sequence,
    plan_transfer,
)

ROBOT = paper_robot()
FAB = Path(__file__).resolve().parents[1] / "examples" / "stations" / "fab.toml"


@pytest.fixture(scope="module")
def fab():
    return load_stations(FAB)


def test_example_file_reads_and_foup_slot_heights(fab):
    smap, opts = fab
    foup = smap["foup1"]
    assert foup.kind is StationKind.FOUP and foup.slots == 25
    assert foup.angle == pytest.approx(math.pi / 2)
    assert foup.slot_height(5) == pytest.approx(0.040 + 4 * 0.010)
    with pytest.raises(PlanningError, match="slots 1..25"):
        foup.slot_height(26)
    assert opts.lift == 0.008


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_unknown_key_names_its_path(tmp_path):
    p = _write(tmp_path, '[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\npitch = 1\n')
    with pytest.raises(ConfigFileError, match=r"stations\.a\.pitch: is not a known key"):
        load_stations(p)


@pytest.mark.parametrize(
    "body, match",
    [
        ('[stations.a]\nkind = "oven"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\n', r"stations\.a\.kind"),
        ('[stations.a]\nkind = "chamber"\nangle_deg = 0\nheight = 0.1\n', r"stations\.a\.radius: is required"),
        (
            '[stations.a]\nkind = "foup"\nangle_deg = 0\nradius = 0.6\nslot1_height = 0.1\nslot_pitch = 0.01\n'
            "slots = 0\n",
            r"stations\.a\.slots",
        ),
        ('[stations.a]\nkind = "chamber"\nangle_deg = "x"\nradius = 0.6\nheight = 0.1\n', r"angle_deg"),
        (
            '[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\n[transfer]\nspeed = 1\n',
            r"transfer\.speed",
        ),
        ("[station.a]\n", r"station: is not a known key"),
        # a value with its unit, the rule with it (issue 23)
        (
            '[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = -0.6\nheight = 0.1\n',
            r"stations\.a\.radius = -0\.6 m: must be > 0 m",
        ),
        (
            '[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\n[transfer]\ndwell = -1\n',
            r"transfer\.dwell = -1 s: must be >= 0 s",
        ),
        (
            '[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\n[transfer]\nlaw = 0\n',
            r"transfer\.law: 0 is not one of quintic",
        ),
        ('[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.6\nheight = 0.1\n[stations.b\n', r"invalid TOML"),
    ],
)
def test_bad_station_files_give_clear_errors(tmp_path, body, match):
    with pytest.raises(ConfigFileError, match=match):
        load_stations(_write(tmp_path, body))


def test_yaml_station_file(tmp_path):
    p = _write(
        tmp_path,
        "stations:\n  ll:\n    kind: load_lock\n    angle_deg: -90\n    radius: 0.6\n    height: 0.08\n",
        "s.yaml",
    )
    smap, _ = load_stations(p)
    assert smap["ll"].kind is StationKind.LOAD_LOCK


def test_unreachable_station_names_station_radius_and_reach():
    smap = StationMap((Station("far", StationKind.CHAMBER, 0.0, 0.80, 0.1),))
    with pytest.raises(UnreachableStationError, match=r"station far.*0\.8 m.*0\.75"):
        plan_transfer(ROBOT, smap, "pick far")
    smap = StationMap((Station("edge", StationKind.CHAMBER, 0.0, 0.74999, 0.1),))
    with pytest.raises(UnreachableStationError, match=r"station edge.*singularity"):
        smap.check_reachable(ROBOT)
    smap = StationMap((Station("high", StationKind.CHAMBER, 0.0, 0.6, 0.349),))
    with pytest.raises(UnreachableStationError, match=r"station high.*Z axis"):
        plan_transfer(ROBOT, smap, "pick high")


def test_sequence_parsing_and_errors():
    steps = parse_sequence("pick foup1:5, place chamber_a, swap chamber_a loadlock")
    assert [(s.action, s.station, s.slot) for s in steps] == [
        ("pick", "foup1", 5),
        ("place", "chamber_a", 1),
        ("pick", "chamber_a", 1),
        ("place", "loadlock", 1),
    ]
    for bad in ("jump foup1", "pick", "pick foup1:x", ""):
        with pytest.raises(PlanningError):
            parse_sequence(bad)


def test_place_without_wafer_is_an_error(fab):
    with pytest.raises(PlanningError, match="carries no wafer"):
        plan_transfer(ROBOT, fab[0], "place chamber_a")
    with pytest.raises(PlanningError, match="no station named"):
        plan_transfer(ROBOT, fab[0], "pick nowhere")


def test_pick_place_plan_segments_cycle_time_and_limits(fab):
    smap, opts = fab
    plan = plan_transfer(ROBOT, smap, "pick foup1:5, place chamber_a", options=opts, stretch=True)
    labels = [s.label for s in plan.segments]
    assert labels == [
        "pick foup1:5 / extend",
        "pick foup1:5 / lift",
        "pick foup1:5 / retract",
        "place chamber_a / approach",
        "place chamber_a / extend",
        "place chamber_a / lower",
        "place chamber_a / retract",
    ]
    assert plan.cycle_time == pytest.approx(plan.segments[-1].t_end)
    assert all(a.t_end == pytest.approx(b.t_start) for a, b in zip(plan.segments, plan.segments[1:]))
    assert plan.report.ok
    traj = plan.trajectory
    # the wafer centre sits exactly at each station at the end of its extend
    for seg, st, slot in ((plan.segments[0], smap["foup1"], 5), (plan.segments[4], smap["chamber_a"], 1)):
        x = forward_kinematics(ROBOT, traj.sample(seg.t_end).q)
        assert x[0] == pytest.approx(st.radius * math.cos(st.angle), abs=1e-12)
        assert x[1] == pytest.approx(st.radius * math.sin(st.angle), abs=1e-12)
    # after the lift the blade is lift/2 above slot 5
    z_after = traj.sample(plan.segments[1].t_end).q[3]
    assert z_after == pytest.approx(smap["foup1"].slot_height(5) + opts.lift / 2)
    # slip honoured with the 300 mm wafer on the controller grid while carried
    s = traj.sample_grid(250e-6)
    grip = WaferGrip()
    carried = np.zeros(len(s.t), bool)
    for seg in plan.segments:
        if seg.carrying:
            carried |= (s.t >= seg.t_start) & (s.t <= seg.t_end)
    a = np.hypot(*blade_acceleration(ROBOT, s.q, s.qd, s.qdd).T)
    lim = grip.max_acceleration(ROBOT.gravity, s.qdd[:, 3])  # normal force changes with the lift's acceleration
    assert np.all(a[carried] <= lim[carried] * (1 + 1e-6))
    # continuity across segment boundaries
    assert np.abs(np.diff(s.q, axis=0)).max() < 0.01


def test_unstretched_plan_reports_the_slip_violation(fab):
    smap, opts = fab
    plan = plan_transfer(ROBOT, smap, "swap foup1:1 aligner", options=opts)
    v = [x for x in plan.report.violations if x.quantity == "slip"]
    assert v
    segments = {s.label: s for s in plan.segments}
    assert any(not s.carrying for s in plan.segments)  # the empty-blade moves exist, and must report no slip
    mu, g, dt = 0.25, ROBOT.gravity, 1e-4  # WaferGrip's default friction, friction-held (no vacuum)
    for x in v:
        seg = segments[x.segment]
        # slip is checked only while a wafer is on the blade, and the worst instant lies inside its segment
        assert seg.carrying, x
        assert seg.t_start <= x.time <= seg.t_end, x
        # the reported peak is the tool point's horizontal acceleration, here by central differences of the
        # forward kinematics (not the Jacobian the planner uses), above μ·(g + z̈) at that instant
        t = np.array([x.time - dt, x.time, x.time + dt])
        s = plan.trajectory.sample(t)
        xy = forward_kinematics(ROBOT, s.q)[:, :2]
        a_fd = np.hypot(*((xy[2] - 2.0 * xy[1] + xy[0]) / dt**2))
        assert x.value == pytest.approx(a_fd, rel=1e-4), x
        assert x.limit == pytest.approx(mu * (g + s.qdd[1, 3]), rel=1e-12), x
        assert x.value > x.limit


def test_cli_plan_prints_and_saves(tmp_path):
    out = tmp_path / "plan.npz"
    res = CliRunner().invoke(
        app, ["plan", str(FAB), "--sequence", "pick foup1:5, place chamber_a", "--out", str(out), "--wafer", "300"]
    )
    assert res.exit_code == 0, res.output
    assert "cycle time" in res.output and "place chamber_a / lower" in res.output and "slip" in res.output
    data = np.load(out)
    assert data["q"].shape[1] == 4 and data["t"][1] == pytest.approx(250e-6)
    csv = tmp_path / "plan.csv"
    res = CliRunner().invoke(app, ["plan", str(FAB), "-s", "pick aligner", "--out", str(csv)])
    assert res.exit_code == 0, res.output
    assert csv.read_text().splitlines()[0].startswith("t,q_shoulder")


def test_cli_plan_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[stations.a]\nkind = "chamber"\nangle_deg = 0\nradius = 0.9\nheight = 0.1\n')
    res = CliRunner().invoke(app, ["plan", str(bad), "-s", "pick a"])
    assert res.exit_code == 2 and "station a" in res.output
    res = CliRunner().invoke(app, ["plan", str(FAB), "-s", "pick foup1:5, place chamber_a", "--no-stretch"])
    assert res.exit_code == 1 and "slip" in res.output


def _with_shoulder_limits(lo, hi):
    lim = ROBOT.limits
    return ROBOT.model_copy(
        update={"limits": lim.model_copy(update={"shoulder": lim.shoulder.model_copy(update={"position": (lo, hi)})})}
    )


def test_front_pose_branch_keeps_the_radial_path_inside_the_limits(fab):
    """The issue's route FOUP → aligner → load lock → chamber → FOUP: from the aligner (θS ≈ 2.09 out there) the
    load lock's front pose nearest in θS is 3.212 rad, inside [−3.3, 3.3], but its extend would end at
    θS = 3.917; the branch one turn lower (−3.071 → −2.366) is the one whose whole radial path fits."""
    smap, opts = fab
    seq = "pick foup1, place aligner, pick aligner, place loadlock, pick loadlock, place chamber_a, "
    seq += "pick chamber_a, place foup1"
    plan = plan_transfer(ROBOT, smap, seq, options=opts)
    s = plan.trajectory.sample_grid(1e-3)
    for i, lim in enumerate(ROBOT.limits.as_tuple()):
        lo, hi = lim.position
        assert lo <= s.q[:, i].min() and s.q[:, i].max() <= hi
    seg = {g.label: g for g in plan.segments}
    q_front = plan.trajectory.sample(seg["place loadlock / approach"].t_end).q
    assert q_front[0] == pytest.approx(-3.0711, abs=1e-3)
    q_at = plan.trajectory.sample(seg["place loadlock / extend"].t_end).q
    assert q_at[0] == pytest.approx(-2.3662, abs=1e-3)
    # the wafer centre is at the load lock there (the shift by a whole turn is the same pose)
    x = forward_kinematics(ROBOT, q_at)
    ll = smap["loadlock"]
    assert x[:2] == pytest.approx([ll.radius * math.cos(ll.angle), ll.radius * math.sin(ll.angle)], abs=1e-12)


def test_front_pose_branch_nearest_the_previous_pose_among_those_that_fit():
    """Shoulder limits [−2π, 2π] let both branches of a station at 0° fit; the one nearer the previous pose is
    taken (the shorter approach), from either side."""
    robot = _with_shoulder_limits(-2 * math.pi, 2 * math.pi)
    smap = StationMap(
        (
            Station("a", StationKind.CHAMBER, 0.0, 0.6, 0.1),
            Station("b", StationKind.CHAMBER, math.radians(170), 0.6, 0.1),
        )
    )
    for start_shoulder, expect in ((2.0, -1.5 + 2 * math.pi), (-2.0, -1.5)):
        start = np.array([start_shoulder, 3.0, -1.5, 0.1])
        plan = plan_transfer(robot, smap, "pick a", start=start, wafer=None)
        q_front = plan.trajectory.sample(plan.segments[0].t_end).q
        assert q_front[0] == pytest.approx(expect, abs=2e-3)


def test_station_whose_radial_path_fits_no_shoulder_branch_is_refused():
    robot = _with_shoulder_limits(-1.6, 1.0)
    smap = StationMap(
        (Station("ok", StationKind.CHAMBER, 0.0, 0.66, 0.12), Station("behind", StationKind.ALIGNER, math.pi, 0.5, 0.1))
    )
    plan_transfer(robot, smap, "pick ok", wafer=None)  # θS −1.5 … −0.61 fits
    with pytest.raises(
        UnreachableStationError, match=r"station behind \(aligner\) at 180°.*shoulder over 1.6416..2.0944"
    ):
        plan_transfer(robot, smap, "pick ok, place behind", wafer=None)
    with pytest.raises(UnreachableStationError, match=r"station behind.*shoulder's position limits \[-1\.6, 1\]"):
        smap.check_reachable(robot)
