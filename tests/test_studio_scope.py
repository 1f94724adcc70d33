"""The studio's scope tools and its slower views, without a browser (the page: tests/test_studio_browser.py).

Cursors and the pre-trigger are checked on signals whose readings and crossings are known in closed form; the
safety events against the run's own current command; the Monte-Carlo envelope (the batch runner) against the same
draws run one by one; the disturbance steps (the compiled simulator) against the linear closed loop built here with
python-control from the loop analysis' parts, and the coupling against ``loop_analysis``.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from scaralab.analysis.loops import loop_analysis
from scaralab.model.records import JOINT_NAMES
from scaralab.studio import Studio, Workbench, apply_inputs, default_session, initial_tuning, scenario_of
from scaralab.studio.engine import DISTURBANCE_FRACTION, DISTURBANCE_STEP_TIME_S, SCOPE_SIGNALS, MoveView
from scaralab.studio.views import cursor_readout, disturbance_json, move_figure, move_json, trigger_window

ERROR = "following error q_ref − q"


def _view(t: np.ndarray, y: np.ndarray, events=()) -> MoveView:
    """A run whose every scope signal is ``y`` (T, 4) in SI units."""
    sig = {name: y for name in SCOPE_SIGNALS}
    zero = np.zeros((t.size, 2))
    return MoveView(t=t, error=y, signals=sig, wafer_path=zero, wafer_error=zero, max_error=(0.0,) * 4,
                    rms_error=(0.0,) * 4, final_error=(0.0,) * 4, diverged=None, seconds=0.0,
                    events=tuple(events))  # fmt: skip


def test_cursors_read_the_signal_between_samples():
    t = np.linspace(0.0, 1.0, 1001)
    y = np.stack([3e-6 * t, np.sin(2 * np.pi * t) * 1e-6, -2e-6 + 0 * t, 0 * t], axis=1)  # rad
    r = cursor_readout(_view(t, y), ERROR, 0.1234, 0.75)
    assert r["dt"] == pytest.approx(0.75 - 0.1234) and r["unit"] == "µrad"
    shoulder, elbow, wrist = r["axes"]
    assert shoulder["y1"] == pytest.approx(3 * 0.1234, rel=1e-12)  # linear: interpolation exact
    assert shoulder["dy"] == pytest.approx(3 * (0.75 - 0.1234), rel=1e-12)
    assert elbow["y2"] == pytest.approx(-1.0, abs=1e-12)  # sin(1.5π), a sample
    assert elbow["y1"] == pytest.approx(math.sin(2 * math.pi * 0.1234), abs=2e-5)  # between samples: chord error
    assert wrist["dy"] == 0.0
    for t1, t2, match in ((-0.1, 0.5, "t1 = -0.1 s is outside the run"), (0.1, 1.5, "t2 = 1.5 s"),
                          ("abc", 0.5, "t1 = 'abc': not a number"), (float("nan"), 0.5, "finite")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            cursor_readout(_view(t, y), ERROR, t1, t2)
    with pytest.raises(ValueError, match="not a signal"):
        cursor_readout(_view(t, y), "nope", 0.1, 0.2)


def test_the_trigger_finds_the_first_crossing_and_its_window():
    t = np.linspace(0.0, 1.0, 101)  # 10 ms samples
    ramp = 100e-6 * t  # 100 µrad/s
    y = np.stack([ramp, 50e-6 - ramp, np.full_like(t, 20e-6), 0 * t], axis=1)
    v = _view(t, y)
    w = trigger_window(v, ERROR, "shoulder", 37.5, 0.1, 0.2)
    assert w["crossing_s"] == pytest.approx(0.375, abs=1e-12)  # between the samples 0.37 and 0.38: interpolated
    assert (w["start_s"], w["end_s"]) == (pytest.approx(0.275), pytest.approx(0.575))
    falling = trigger_window(v, ERROR, "elbow", 10.0, 0.5, 0.9)  # 50 → −50 µrad: 10 at 0.4 s, a sample
    assert falling["crossing_s"] == pytest.approx(0.4, abs=1e-12)
    assert (falling["start_s"], falling["end_s"]) == (0.0, 1.0)  # clipped to the run
    never = trigger_window(v, ERROR, "wrist", 30.0, 0.1, 0.1)
    assert never["crossing_s"] is None and never["start_s"] is None
    assert trigger_window(v, ERROR, "wrist", 20.0, 0.1, 0.1)["crossing_s"] == 0.0  # at it from the start
    # the figure shows the window and marks the crossing
    fig = move_figure(v, window=w)
    assert fig["layout"]["xaxis"]["range"] == [w["start_s"], w["end_s"]]
    assert [s["x0"] for s in fig["layout"]["shapes"]] == [w["crossing_s"]]
    for kw, match in (({"threshold": "x"}, "threshold = 'x'"), ({"pre_s": -0.1}, "pre_s = -0.1 s"),
                      ({"axis": "z"}, "not a rotary axis"), ({"post_s": float("inf")}, "finite")):  # fmt: skip
        args = {"signal": ERROR, "axis": "shoulder", "threshold": 1.0, "pre_s": 0.1, "post_s": 0.1, **kw}
        with pytest.raises(ValueError, match=match):
            trigger_window(v, **args)


def test_the_trigger_on_a_run_and_its_refusal_through_the_request(tmp_path):
    studio = Studio(folder=tmp_path)
    trig = {"signal": "current command", "axis": "shoulder", "threshold": 2.0, "pre_s": 0.05, "post_s": 0.2}
    r = studio.move(trigger=trig)
    res = studio._run(studio.tuning)
    i = res.signals["current command"][:, 0]
    k = int(np.flatnonzero(i >= 2.0)[0])  # the shoulder's current starts below 2 A and rises through it first
    assert i[0] < 2.0 and res.t[k - 1] <= r["trigger"]["crossing_s"] <= res.t[k]
    assert r["figure"]["layout"]["xaxis"]["range"] == [r["trigger"]["start_s"], r["trigger"]["end_s"]]
    body = json.dumps({"trigger": {**trig, "threshold": "abc"}}).encode()
    status, _, out = studio.handle("POST", "/api/move", body)
    assert status == 422 and "threshold = 'abc'" in json.loads(out)["error"]
    status, _, out = studio.handle("POST", "/api/move", json.dumps({"trigger": {"signal": ERROR}}).encode())
    assert status == 400 and "trigger" in json.loads(out)["error"]
    status, _, out = studio.handle("POST", "/api/cursors", json.dumps({"signal": ERROR, "t1": 0.1, "t2": 9}).encode())
    assert status == 422 and "t2 = 9 s is outside the run" in json.loads(out)["error"]
    status, _, out = studio.handle("POST", "/api/cursors", json.dumps({"signal": ERROR, "t1": 0.1, "t2": 0.3}).encode())
    assert status == 200 and json.loads(out)["dt"] == pytest.approx(0.2)


def test_safety_events_are_marked_on_the_time_axis():
    """A speed gain that drives the shoulder's current command into its limit: the run's event is at the first
    sample where |i_cmd| reaches the limit, and the scope marks it on every chart with its kind and axis."""
    session = default_session()
    tuning = apply_inputs(session, initial_tuning(session), {"cascade.shoulder.speed_p": "400"}).tuning
    view = Workbench(session).move(tuning)
    limit = scenario_of(session, tuning).robot.drives.shoulder.motor.peak_current
    events = [e for e in view.events if e["kind"] == "current_limit" and e["axis"] == "shoulder"]
    assert len(events) == 1
    i = view.signals["current command"][:, 0]
    first = int(np.flatnonzero(np.abs(i) >= limit * (1 - 1e-12))[0])
    assert events[0]["time"] == pytest.approx(view.t[first], abs=1e-12)
    out = move_json(view, signals=[ERROR, "current command"])
    assert out["events"][0]["kind"] == "current_limit"
    layout = out["figure"]["layout"]
    lines = [s for s in layout["shapes"] if s["x0"] == events[0]["time"]]
    assert len(lines) == 1 and lines[0]["yref"] == "paper"  # one line through both charts
    assert any(a["text"] == "current_limit (shoulder)" for a in layout["annotations"])


def test_the_envelope_is_the_quantiles_of_its_draws():
    """p5/p50/p95 of the batch runner's draws equal those of the same scenarios simulated one by one; the draws
    differ (model error and payload), the quantiles are ordered, the scope draws one band per axis and signal."""
    from scaralab import simulate

    session = default_session()
    wb = Workbench(session)
    tuning = initial_tuning(session)
    env = wb.envelope(tuning, draws=4)
    pairs = wb.envelope_scenarios(tuning, draws=4)
    top = max(wb.spec.plants.payloads_kg)
    assert env.diverged == 0 and len(set(env.payloads_kg)) == 4 and all(0 <= m <= top for m in env.payloads_kg)
    assert all(sc.mismatch.random_spread == 0.1 and sc.seed == k + 1 for k, (_, sc) in enumerate(pairs))
    one_by_one = np.stack([simulate(sc).error for _, sc in pairs])
    q = env.quantiles[ERROR]
    np.testing.assert_allclose(q, np.percentile(one_by_one, [5, 50, 95], axis=0), rtol=0, atol=1e-15)
    assert np.all(q[0] <= q[1]) and np.all(q[1] <= q[2])
    assert np.max(q[2, :, :3] - q[0, :, :3]) > 1e-6  # the draws differ by more than a µrad somewhere
    fig = move_figure(wb.move(tuning), signals=[ERROR, "current command"], envelope=env)
    fills = [d for d in fig["data"] if d.get("fill") == "tonexty"]
    assert len(fills) == 6 and len(fig["data"]) == 2 * (3 + 9)
    with pytest.raises(ValueError, match="draws = 1"):
        wb.envelope(tuning, draws=1)
    with pytest.raises(ValueError, match="draws = 1"):
        wb.envelope_scenarios(tuning, draws=1)
    with pytest.raises(ValueError, match="spread = 1.0"):
        wb.envelope_scenarios(tuning, spread=1.0)


def _linear_step(scenario, q, j: int, step: float, t: np.ndarray) -> np.ndarray:
    """The closed loop's response (T, 4) of every position to a torque step on axis j, from the loop analysis'
    parts (plant with its torque input, delay, sensing, the law's linear model) joined by python-control."""
    import control as ct

    from scaralab.analysis import loops as lp

    cfg = scenario.servo
    _, robot, cond, nominal = lp._resolve(scenario, None, None, None)
    nmat = np.array(cfg.control_law.command_matrix(cfg, nominal, q), float)
    eye = np.eye(4)
    names = lp._names
    parts = [lp._plant(robot, q, cfg, cond, nominal, np.zeros(4, bool), torque_input=True),
             lp._delay_line(cond.delay_samples, cfg.servo_period), *lp._sensing(cfg, cond),
             cfg.control_law.linear_controller(cfg, nominal, q),
             lp._ss([], [], [], -eye, cfg.servo_period, names("q"), names("e"), "error"),
             lp._ss([], [], [], nmat, cfg.servo_period, names("uc"), names("c"), "N")]  # fmt: skip
    sys = ct.interconnect(parts, inplist=[f"t{j}"], outlist=[f"q{k}" for k in range(4)], check_unused=False)
    u = np.where(t >= DISTURBANCE_STEP_TIME_S - 1e-12, step, 0.0)
    return np.asarray(ct.forced_response(sys, T=t, U=u).outputs).T


def test_disturbance_steps_follow_the_linear_closed_loop():
    """Without friction and with ideal sensors, the simulated steps (the studio's runs) follow the linear closed
    loop from the loop analysis' parts, the own axis and the coupled ones; with the scenario's conditions the
    studio's view carries the step sizes and the coupling of ``loop_analysis``."""
    from scaralab import simulate

    session = default_session()
    wb = Workbench(session)
    tuning = initial_tuning(session)
    sc = scenario_of(session, tuning)
    q = wb.pose(tuning, sc)
    ideal = sc.conditions.model_copy(update={"friction": False, "ideal_sensors": True})
    steps, scenarios = wb.disturbance_scenarios(tuning, conditions=ideal)
    for j in range(3):
        drive = sc.robot.drives.as_tuple()[j]
        assert steps[j] == pytest.approx(DISTURBANCE_FRACTION * drive.motor.torque_constant * drive.motor.peak_current)
        res = simulate(scenarios[j])
        got = res.q - res.q_ref
        want = _linear_step(dataclasses.replace(sc, conditions=ideal), q, j, steps[j], res.t)
        peak = np.max(np.abs(want[:, j]))
        assert peak > 1e-6
        # the two agree to about 1e-8 of the peak on this machine
        np.testing.assert_allclose(got[:, :3], want[:, :3], rtol=0, atol=1e-5 * peak)
    view = wb.disturbance(tuning)
    out = disturbance_json(view)
    la = loop_analysis(sc, pose=q, friction_check=False)
    assert [s["axis"] for s in out["steps"]] == list(JOINT_NAMES[:3]) and out["diverged"] == []
    for s, resp in zip(out["steps"], view.response, strict=True):
        k = JOINT_NAMES.index(s["axis"])
        assert s["peak_urad"] == pytest.approx(np.max(np.abs(resp[:, k])) * 1e6)
        assert s["coupled_axis"] != s["axis"]
    assert len(out["coupling"]) == 6
    for pair in out["coupling"]:
        i, k = JOINT_NAMES.index(pair["from"]), JOINT_NAMES.index(pair["to"])
        assert i != k
        assert pair["peak_db"] == pytest.approx(20 * np.log10(la.mimo.coupling[:, i, k].max()), rel=1e-9)


def test_a_failed_envelope_leaves_the_move_shown(tmp_path, monkeypatch):
    """Where every draw of the envelope diverges (its ValueError), the move is answered as without it, with the
    reason beside the envelope's box."""
    studio = Studio(folder=tmp_path)
    plain = studio.move()

    def diverged(*args, **kwargs):
        raise ValueError("every one of the 8 model-error runs diverged: no envelope")

    monkeypatch.setattr(studio.workbench, "envelope", diverged)
    out = studio.move(envelope=True)
    assert out["envelope"] is None and "diverged" in out["envelope_error"]
    assert out["figure"] == plain["figure"] and plain["envelope_error"] is None
