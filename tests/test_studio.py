"""The studio's state and computations without a browser (the page itself: tests/test_studio_browser.py).

The loops the page shows are computed by the studio's own path (the tuner's LoopSet plant side kept per pose, the
law's model per change); they are checked here against the independent path, ``scaralab.loop_analysis`` (its own
python-control interconnection of the whole loop), on three laws, stable and unstable, with a payload and a pose
away from the move's start. The saved scenario file is checked by running it through ``scaralab simulate``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab.analysis.loops import loop_analysis
from scaralab.cli.app import app
from scaralab.io import load_scenario
from scaralab.studio import (
    DEFAULT_SCENARIO,
    HOST,
    Session,
    Studio,
    StudioServer,
    Workbench,
    apply_inputs,
    default_session,
    fields_of,
    initial_tuning,
    save_tuning,
    scenario_of,
    session_from_file,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "scenarios"


def _session(law: str) -> Session:
    data = copy.deepcopy(dict(DEFAULT_SCENARIO))
    data["servo"]["law"] = law
    return Session(data=data, base=Path.cwd())


def _compare(view, ref):
    assert view.stable == ref.stable
    for a, r in zip(view.axes, ref.axes.values()):
        for mine, theirs in (
            (a.gain_margin_db, r.margins.gain_margin_db),
            (a.phase_margin_deg, r.margins.phase_margin_deg),
            (a.delay_margin_s, r.margins.delay_margin_s),
            (a.peak_sensitivity, r.peak_sensitivity),
        ):
            if math.isfinite(theirs):
                assert mine == pytest.approx(theirs, rel=1e-8, abs=1e-10), a.name
            else:
                assert not math.isfinite(mine) and (math.isnan(mine) == math.isnan(theirs)), a.name
        np.testing.assert_allclose(a.open_loop, r.open_loop, rtol=1e-6)  # |L| reaches 1e8 at 0.05 Hz
        np.testing.assert_allclose(a.complementary, r.complementary, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize(
    "law, values",
    [
        (
            "independent",
            {
                "pose.elbow_deg": "90",
                "pose.wrist_deg": "-45",
                "payload.mass": "1.0",
                "payload.offset": "0.15",
                "cascade.elbow.speed_p": "120",
            },
        ),  # fmt: skip
        ("computed_torque", {"pose.elbow_deg": "150", "computed_torque.shoulder.natural_frequency": "200"}),
        ("dob", {"pose.elbow_deg": "30", "dob.wrist.cutoff_hz": "60"}),
        ("independent", {"cascade.shoulder.speed_p": "900"}),  # unstable
    ],
)
def test_loops_equal_loop_analysis(law, values):
    session = _session(law)
    applied = apply_inputs(session, initial_tuning(session), values)
    assert applied.errors == {}
    wb = Workbench(session)
    view = wb.loops(applied.tuning)
    ref = loop_analysis(scenario_of(session, applied.tuning), pose=view.q, friction_check=False)
    _compare(view, ref)
    if values.get("cascade.shoulder.speed_p") == "900":
        assert not view.stable and view.spectral_radius > 1.0
    else:
        assert view.stable
    # a gain change at the same pose reuses the plant side; a current-loop change builds another
    again = apply_inputs(session, applied.tuning, {"cascade.wrist.current_p": "12"}).tuning
    assert len(wb._plants) == 1
    wb.loops(again)
    assert len(wb._plants) == 2  # the current loop is part of the plant side: a new one


def test_payload_reaches_the_plant():
    """The payload changes the true robot's inertia, so the shoulder's margins move (not only the file)."""
    session = default_session()
    t0 = initial_tuning(session)
    wb = Workbench(session)
    heavy = apply_inputs(session, t0, {"payload.mass": "1.0", "payload.offset": "0.2"}).tuning
    assert heavy.payload_inertia == pytest.approx(1.0 * 0.5 * 0.15**2)
    assert scenario_of(session, heavy).robot.payload.mass == 1.0
    over = apply_inputs(session, t0, {"payload.mass": "2.0"})  # the paper robot's rated payload is 1 kg
    assert "rated_payload" in over.errors["payload.mass"] and over.tuning.payload_mass == t0.payload_mass
    a, b = wb.loops(t0), wb.loops(heavy)
    assert abs(a.axes[0].phase_margin_deg - b.axes[0].phase_margin_deg) > 1.0


def test_bad_inputs_are_named_and_the_rest_applied():
    session = default_session()
    t0 = initial_tuning(session)
    ap = apply_inputs(
        session,
        t0,
        {
            "cascade.shoulder.speed_p": "abc",
            "cascade.elbow.speed_p": "nan",
            "cascade.wrist.speed_p": "inf",
            "cascade.z.speed_p": "",
            "cascade.shoulder.speed_i": "-5",
            "pose.elbow_deg": "200",
            "pose.wrist_deg": "-30",
            "payload.mass": "-1",
            "cascade.elbow.position_p": "150",
            "cascade.shoulder.speed_schedule_inertia": "",
            "no.such.field": "1",
        },
    )
    e = ap.errors
    assert "'abc' is not a number" in e["cascade.shoulder.speed_p"]
    assert "finite" in e["cascade.elbow.speed_p"] and "finite" in e["cascade.wrist.speed_p"]
    assert "empty" in e["cascade.z.speed_p"]
    assert "speed_i" in e["cascade.shoulder.speed_i"] and ">= 0" in e["cascade.shoulder.speed_i"]
    assert "out of reach" in e["pose.elbow_deg"] and "174.8" in e["pose.elbow_deg"]
    assert ">= 0" in e["payload.mass"]
    assert "not a field" in e["no.such.field"]
    assert set(e) == {"cascade.shoulder.speed_p", "cascade.elbow.speed_p", "cascade.wrist.speed_p", "cascade.z.speed_p",
                      "cascade.shoulder.speed_i", "pose.elbow_deg", "payload.mass", "no.such.field"}  # fmt: skip
    t = ap.tuning  # the good ones applied, the bad ones left as they were
    assert t.servo.cascade.elbow.position_p == 150.0 and t.wrist_deg == -30.0
    assert t.servo.cascade.shoulder.speed_p == t0.servo.cascade.shoulder.speed_p and t.elbow_deg == t0.elbow_deg
    assert t.servo.cascade.shoulder.speed_schedule_inertia is None  # optional: empty is "unset"


def test_fields_carry_the_law_parameters_with_units():
    t = initial_tuning(default_session())
    by = {f.key: f for f in fields_of(t)}
    assert by["cascade.shoulder.speed_p"].unit == "A·s/rad" and by["cascade.z.speed_p"].unit == "A·s/m"
    assert by["cascade.shoulder.speed_p"].value == 80.0 and by["cascade.elbow.position_i"].value == 1000.0
    assert by["cascade.shoulder.speed_schedule_inertia"].optional
    ct = initial_tuning(_session("computed_torque"))
    keys = {f.key for f in fields_of(ct)}
    assert "computed_torque.elbow.damping" in keys and "cascade.elbow.current_p" in keys
    assert "cascade.elbow.speed_p" not in keys  # computed torque reads only the current-loop gains of the cascade
    dob = {f.key: f for f in fields_of(initial_tuning(_session("dob")))}
    assert dob["dob.shoulder.order"].integer and dob["dob.shoulder.cutoff_hz"].unit == "Hz"


def test_saved_scenario_runs_to_the_same_result(tmp_path):
    """The saved file loads to the same servo and payload, and ``scaralab simulate`` prints the figures the page
    shows (the same compiled run)."""
    session = session_from_file(EXAMPLES / "shoulder_180_independent.toml")
    t = apply_inputs(session, initial_tuning(session), {"cascade.shoulder.speed_p": "95", "payload.mass": "0.128",
                                                        "payload.offset": "0.15"}).tuning  # fmt: skip
    path = save_tuning(session, t, tmp_path / "tuned.toml")
    sc = load_scenario(path)
    assert sc.servo == t.servo and sc.robot.payload == t.payload
    back = initial_tuning(session_from_file(path))  # loaded back
    assert back.servo == t.servo and back.payload == t.payload
    move = Workbench(session).move(t)
    assert move.diverged is None
    res = CliRunner().invoke(app, ["simulate", str(path)])
    assert res.exit_code == 0, res.output
    for j, axis in enumerate(("shoulder", "elbow", "wrist")):
        row = re.search(rf"{axis}\s*│\s*([-0-9.e+]+) mrad", res.output)
        assert row is not None, res.output
        assert float(row.group(1)) == float(f"{move.max_error[j] * 1e3:.4g}")
    with pytest.raises(Exception, match=r"\.toml"):
        save_tuning(session, t, tmp_path / "tuned.txt")


def test_relative_robot_file_is_rewritten_for_the_saved_folder(tmp_path):
    robots = Path(__file__).resolve().parent.parent / "examples" / "robots"
    data = copy.deepcopy(dict(DEFAULT_SCENARIO))
    data["robot"] = {"file": "paper.toml"}
    session = Session(data=data, base=robots)
    out = save_tuning(session, initial_tuning(session), tmp_path / "sub" / "s.toml")
    assert load_scenario(out).robot.name == scenario_of(session, initial_tuning(session)).robot.name


def test_requests_answer_and_refuse(tmp_path):
    studio = Studio(folder=tmp_path)
    status, kind, body = studio.handle("GET", "/")
    assert status == 200 and b"plotly.min.js" in body and kind.startswith("text/html")
    status, kind, body = studio.handle("GET", "/static/plotly.min.js")
    assert status == 200 and len(body) > 1_000_000  # the bundled library, served from the package
    assert studio.handle("GET", "/static/../model.py")[0] == 404
    assert studio.handle("POST", "/api/analyze", b"{not json")[0] == 400
    assert studio.handle("POST", "/api/save", b"{}")[0] == 400
    status, _, body = studio.handle("POST", "/api/tune", json.dumps({"certify": "yes"}).encode())
    assert status == 400 and "certify = 'yes'" in json.loads(body)["error"] and not studio.tune_status()["stage"]
    status, _, body = studio.handle("POST", "/api/load", json.dumps({"path": "missing.toml"}).encode())
    assert status == 422 and "missing.toml" in json.loads(body)["error"]
    status, _, body = studio.handle(
        "POST", "/api/analyze", json.dumps({"values": {"cascade.elbow.speed_p": "x"}, "changed": None}).encode()
    )
    out = json.loads(body)
    assert status == 200 and "not a number" in out["errors"]["cascade.elbow.speed_p"] and out["loops"]["stable"]
    status, _, body = studio.handle(
        "POST",
        "/api/analyze",
        json.dumps(
            {"values": {"cascade.shoulder.speed_p": "900"}, "changed": "cascade.shoulder.speed_p"}
        ).encode(),  # fmt: skip
    )
    out = json.loads(body)
    assert not out["loops"]["stable"] and "unstable" in out["errors"]["cascade.shoulder.speed_p"]
    status, _, body = studio.handle("POST", "/api/save", json.dumps({"path": "a.toml"}).encode())
    assert status == 200 and (tmp_path / "a.toml").exists()
    assert load_scenario(tmp_path / "a.toml").servo.cascade.shoulder.speed_p == 900.0


def test_the_server_listens_on_loopback_only():
    server = StudioServer(Studio(), 0)
    try:
        assert server.server_address[0] == HOST == "127.0.0.1"
    finally:
        server.server_close()
    with pytest.raises(ValueError, match="port"):
        StudioServer(Studio(), 70000)


def test_workspace_map_equals_loop_analysis_at_its_plants():
    """The heat map's worst margins (the tuner's grid measure over its plant set) against the exact loop analysis
    of the same plant: the session's robot with the payload of the cell, the controller's model without it."""
    from scaralab.model.records import replace
    from scaralab.tuning.plants import _payload, scenario_parts
    from scaralab.tuning.spec import PlantSet, TuningSpec

    spec = TuningSpec(plants=PlantSet(elbow_deg=(0.0, 120.0), wrist_deg=(-90.0, 30.0), payloads_kg=(0.0, 1.0)))
    session = default_session()
    tuning = apply_inputs(session, initial_tuning(session), {"cascade.elbow.speed_p": "150"}).tuning
    view = Workbench(session, spec).workspace(tuning)
    assert view.gm_db.shape == (2, 2, 2) and view.stable.all()
    servo, robot, nominal, cond = scenario_parts(scenario_of(session, tuning))
    for k, m in enumerate(spec.plants.payloads_kg):
        rob = replace(robot, payload=_payload(m, spec.plants.payload_offset).model_dump())
        for i, e in enumerate(spec.plants.elbow_deg):
            for j, wr in enumerate(spec.plants.wrist_deg):
                q = [0.0, math.radians(e), math.radians(wr), 0.5 * sum(robot.limits.z.position)]
                ref = loop_analysis(servo, rob, q, conditions=cond, nominal=nominal, friction_check=False)
                axes = list(ref.axes.values())[:3]
                assert view.gm_db[k, i, j] == pytest.approx(min(a.margins.gain_margin_db for a in axes), abs=0.05)
                assert view.pm_deg[k, i, j] == pytest.approx(min(a.margins.phase_margin_deg for a in axes), abs=0.1)
                assert view.ms[k, i, j] == pytest.approx(max(a.peak_sensitivity for a in axes), rel=0.01)


def test_scope_signals_and_the_pinned_tuning(tmp_path):
    """The scope's traces are the run's signals (decimated, in display units); a pinned tuning A stays as it was
    while B changes; an unknown signal is refused by name."""
    from scaralab import simulate

    studio = Studio(folder=tmp_path)
    first = studio.move(["current command", "following error q_ref − q"])
    data = first["figure"]["data"]
    assert len(data) == 6 and not first["pinned"]
    res = simulate(scenario_of(studio.session, studio.tuning))
    step = max(1, res.t.size // 1500)
    np.testing.assert_allclose(data[1]["y"], np.round(res.current_cmd[::step, 1], 6), atol=1e-6)  # elbow current
    np.testing.assert_allclose(data[3]["y"], np.round(res.error[::step, 0] * 1e6, 6), atol=1e-6)  # shoulder µrad
    studio.pin()
    studio.analyze({"cascade.shoulder.speed_p": "120"})
    both = studio.move()
    names = [t["name"] for t in both["figure"]["data"]]
    assert names == ["shoulder (B)", "elbow (B)", "wrist (B)", "shoulder (A)", "elbow (A)", "wrist (A)"]
    a, b = both["axes"][0], first["axes"][0]
    assert a["a_max_error"] == b["max_error"] and a["max_error"] != b["max_error"]  # A kept, B changed
    status, _, body = studio.handle("POST", "/api/move", json.dumps({"signals": ["no such"]}).encode())
    assert status == 422 and "no such" in json.loads(body)["error"]
    studio.unpin()
    assert not studio.move()["pinned"]


def test_wafer_view_against_the_planar_kinematics(tmp_path):
    """The wafer centre's error equals the difference of the tool point written out by hand (three links, the
    tool point R3 beyond the wrist axis on the blade line), its worst point and band are those of that error, and a
    bad tolerance is refused by name."""
    from scaralab import simulate
    from scaralab.studio.views import wafer_json

    studio = Studio(folder=tmp_path)
    sc = scenario_of(studio.session, studio.tuning)
    res = simulate(sc)
    r = [link.length for link in sc.robot.links.as_tuple()]

    def tool(q):
        a1, a2, a3 = q[:, 0], q[:, 0] + q[:, 1], q[:, 0] + q[:, 1] + q[:, 2]
        return np.stack([r[0] * np.cos(a1) + r[1] * np.cos(a2) + r[2] * np.cos(a3),
                         r[0] * np.sin(a1) + r[1] * np.sin(a2) + r[2] * np.sin(a3)], axis=-1)  # fmt: skip

    err = np.hypot(*(tool(res.q_ref) - tool(res.q)).T) * 1e6
    view = studio._run(studio.tuning)
    w = wafer_json(view, 5.0)
    assert w["worst_um"] == pytest.approx(err.max(), rel=1e-9) and w["worst_t"] == res.t[np.argmax(err)]
    assert w["reference_end_s"] == pytest.approx(1.5, abs=1e-3)  # the paper move's 1.5 s
    after = res.t >= w["reference_end_s"]
    if w["inside_from_s"] is not None:
        assert np.all(err[res.t >= w["inside_from_s"]] <= 5.0)
        assert w["inside_from_s"] == w["reference_end_s"] or err[res.t < w["inside_from_s"]][-1] > 5.0
    else:
        assert err[after][-1] > 5.0
    assert studio.move(tolerance_um=5.0)["wafer"]["worst_um"] == w["worst_um"]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="tolerance"):
            wafer_json(view, bad)
    status, _, body = studio.handle("POST", "/api/move", json.dumps({"tolerance_um": "abc"}).encode())
    assert status == 422 and "tolerance_um" in json.loads(body)["error"]


def test_the_command_refuses_bad_input_before_serving(tmp_path):
    res = CliRunner().invoke(app, ["studio", str(tmp_path / "missing.toml"), "--no-browser"])
    assert res.exit_code == 2 and "missing.toml" in res.output
    res = CliRunner().invoke(app, ["studio", "--port", "70000", "--no-browser"])
    assert res.exit_code == 2 and "port" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[robot]\npreset = "paper"\n[trajectory]\nkind = "nope"\n')
    res = CliRunner().invoke(app, ["studio", str(bad), "--no-browser"])
    assert res.exit_code == 2 and "trajectory" in res.output


def test_the_tuner_from_the_studio_reports_progress_and_applies(tmp_path):
    """The studio's tuner run is scaralab.tune's (the same gains), its progress goes through the plant sides (n of
    n) and the search, and the tuned gains are applied on request."""
    import time

    from scaralab.tuning import tune
    from scaralab.tuning.spec import PlantSet, TuningSpec

    spec = TuningSpec(plants=PlantSet(elbow_deg=(0.0, 120.0), wrist_deg=(30.0,), payloads_kg=(1.0,)))
    studio = Studio(folder=tmp_path, spec=spec)
    assert studio.tune_status() == {"running": False, "stage": None}
    with pytest.raises(ValueError, match="run the tuner first"):
        studio.tune_apply()
    before = studio.tuning
    studio.tune_start()
    seen = []
    while (s := studio.tune_status())["running"]:
        seen.append((s["stage"], s["done"], s["total"]))
        time.sleep(0.02)
    assert s["stage"] == "done" and s["error"] is None and s["plants"] == 2
    direct = tune(scenario_of(studio.session, before), spec, certify_result=False)
    assert studio._tune["result"] == direct.config
    stages = [x[0] for x in seen]
    assert "search" in stages or "plant sides" in stages  # polled while it ran
    assert all(d <= t for st, d, t in seen if st == "plant sides")
    after = Workbench(studio.session).loops(dataclasses.replace(before, servo=direct.config))
    assert [a["gain_margin_db"] for a in s["after"]["axes"]] == [a.gain_margin_db for a in after.axes]
    state = studio.tune_apply()
    assert studio.tuning.servo == direct.config and studio.tuning.elbow_deg == before.elbow_deg
    by = {f["key"]: f["value"] for f in state["fields"]}
    assert by["cascade.elbow.speed_p"] == direct.config.cascade.elbow.speed_p


def test_the_server_answers_its_own_page_only():
    """A request for another host name (DNS rebinding) and a POST that is not JSON (another site's plain form) are
    refused; the page's own requests are answered."""
    import http.client

    from scaralab.studio import start

    server, _ = start(Studio())
    port = server.server_address[1]
    try:

        def ask(method, path, body=None, headers=None):
            con = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
            con.request(method, path, body=body, headers=headers or {})
            r = con.getresponse()
            r.read()
            con.close()
            return r.status

        assert ask("GET", "/api/state") == 200
        assert ask("GET", "/api/state", headers={"Host": "evil.example:80"}) == 421
        assert ask("POST", "/api/save", b'{"path": "x.toml"}', {"Content-Type": "text/plain"}) == 415
        assert ask("POST", "/api/save", b"{}", {"Content-Type": "application/json"}) == 400
    finally:
        server.shutdown()
