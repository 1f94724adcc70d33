"""The studio's page in a real browser: headless Chromium (the system's package, driven by Playwright's Python client;
``make test`` installs it where it is missing) with every request off this machine refused.

The page is loaded with the network blocked twice over: Chromium resolves no host name but 127.0.0.1, and every
request the page makes to any other address is aborted and recorded (the test fails on any). Then: a gain changed
in a field redraws margins and Bode values equal to those of ``scaralab.loop_analysis`` for those gains; bad values
are named beside their fields and the page keeps working; an unstable loop reads "unstable"; the tuning saved from
the page runs in ``scaralab simulate`` to the figures the page shows. The screenshots in docs/images/ are taken here
(with SCARALAB_DOCS_SCREENSHOTS set).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab.analysis.loops import loop_analysis
from scaralab.cli.app import app
from scaralab.studio import Studio, scenario_of, start
from scaralab.studio.headless import CHROMIUM_ARGS
from scaralab.studio.views import plot_indices
from scaralab.tuning.spec import PlantSet, TuningSpec

ROOT = Path(__file__).resolve().parent.parent
# The screenshots of docs/studio.md are taken by these tests: into docs/images/ when SCARALAB_DOCS_SCREENSHOTS is
# set (`SCARALAB_DOCS_SCREENSHOTS=1 .venv/bin/python -m pytest tests/test_studio_browser.py`), else into a folder of
# the run's own, so that a test run leaves the tracked images as they are.
IMAGES = (
    ROOT / "docs" / "images"
    if os.environ.get("SCARALAB_DOCS_SCREENSHOTS")
    else Path(tempfile.mkdtemp(prefix="scaralab-studio-screenshots-"))
)


def chromium_path() -> str:
    """The system's Chromium: $SCARALAB_CHROMIUM, else chromium on the PATH or /usr/bin/chromium. Missing, the
    tests fail (they are never skipped): ``make test`` installs it (apt-get install chromium)."""
    for cand in (os.environ.get("SCARALAB_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium"):
        if cand and Path(cand).is_file():
            return cand
    pytest.fail("no Chromium: install the system's package (make test does: apt-get install -y chromium)")


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    folder = tmp_path_factory.mktemp("studio")
    plants = PlantSet(elbow_deg=(0.0, 120.0), wrist_deg=(-90.0, 30.0), payloads_kg=(1.0,))  # a small map and tuning
    studio = Studio(folder=folder, spec=TuningSpec(plants=plants), envelope_draws=4)  # a short Monte-Carlo band
    server, _ = start(studio)
    blocked: list[str] = []
    profile = tempfile.mkdtemp(prefix="scaralab-chromium-")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile,
            executable_path=chromium_path(),
            headless=True,
            args=list(CHROMIUM_ARGS),
            viewport={"width": 1400, "height": 1000},
        )

        def route(r):
            if urlparse(r.request.url).hostname == "127.0.0.1":
                r.continue_()
            else:
                blocked.append(r.request.url)
                r.abort()

        ctx.route("**/*", route)
        pg = ctx.pages[0] if ctx.pages else ctx.new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(server.url)
        pg.wait_for_function("Number(document.body.dataset.analyses) >= 1", timeout=30_000)
        pg.studio, pg.folder, pg.blocked, pg.js_errors = studio, folder, blocked, errors
        yield pg
        ctx.close()
    server.shutdown()
    shutil.rmtree(profile, ignore_errors=True)


def _set(pg, key: str, text: str) -> None:
    """Type ``text`` into the field ``key`` and press Enter; wait for the redraw it starts."""
    n = int(pg.evaluate("studio.analyses"))
    sel = "#f-" + key.replace(".", "-")
    pg.fill(sel, text)
    pg.press(sel, "Enter")
    pg.wait_for_function(f"studio.analyses > {n}", timeout=30_000)


def _margins(pg) -> dict[tuple[str, str], str]:
    js = "els => els.map(e => [e.dataset.axis, e.dataset.col, e.dataset.value || e.textContent])"
    cells = pg.eval_on_selector_all("#margins td[data-col]", js)
    return {(a, c): v for a, c, v in cells}


def test_page_loads_with_the_network_blocked(page):
    assert page.blocked == [] and page.js_errors == []
    assert page.evaluate("typeof Plotly") == "object"  # the bundled library, from 127.0.0.1
    assert page.inner_text("#stability").startswith("stable")
    page.wait_for_function("Number(document.body.dataset.moves) >= 1", timeout=30_000)
    IMAGES.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(IMAGES / "studio-page.png"), full_page=True)


def test_a_gain_change_shows_the_margins_of_loop_analysis(page):
    _set(page, "cascade.elbow.speed_p", "60")
    _set(page, "pose.elbow_deg", "120")
    studio = page.studio
    sc = scenario_of(studio.session, studio.tuning)
    assert sc.servo.cascade.elbow.speed_p == 60.0
    view = studio.workbench.loops(studio.tuning)
    ref = loop_analysis(sc, pose=view.q, friction_check=False)
    shown = _margins(page)
    for name, axis in ref.axes.items():
        gm = float(shown[(name, "gain_margin_db")])
        assert gm == pytest.approx(axis.margins.gain_margin_db, rel=1e-8)
        assert float(shown[(name, "phase_margin_deg")]) == pytest.approx(axis.margins.phase_margin_deg, rel=1e-8)
        assert float(shown[(name, "delay_margin_ms")]) == pytest.approx(axis.margins.delay_margin_s * 1e3, rel=1e-8)
        assert float(shown[(name, "peak_sensitivity")]) == pytest.approx(axis.peak_sensitivity, rel=1e-8)
    # the Bode plot's curves: |L| of the elbow (trace 3: L, S, T, ∠L per axis) in dB, to the plotted 1e-4 dB
    y = np.array(page.evaluate("document.getElementById('bode').data[4].y"), float)
    x = np.array(page.evaluate("document.getElementById('bode').data[4].x"), float)
    idx = plot_indices(ref.axes["elbow"].frequencies.size)
    np.testing.assert_allclose(x, ref.axes["elbow"].frequencies[idx] / (2 * np.pi), atol=6e-7)  # 1e-6 Hz steps
    want = 20 * np.log10(np.abs(ref.axes["elbow"].open_loop[idx]))
    np.testing.assert_allclose(y, want, atol=2e-4)
    # every curve still drawn after the fast redraw (Plotly.animate drops the curves it is not given): 16 lines
    _set(page, "cascade.elbow.speed_p", "61")  # a gain change at the same pose: the fast path
    _set(page, "cascade.elbow.speed_p", "60")
    lines = page.eval_on_selector_all(
        "#bode .scatterlayer .trace path.js-line", "ps => ps.map(p => p.getAttribute('d') || '')"
    )
    assert len(lines) == 16 and all(len(d) > 50 for d in lines)
    colour = page.eval_on_selector("#margins td[data-axis=elbow][data-col=gain_margin_db]", "e => e.className")
    assert colour == ("pass" if ref.axes["elbow"].margins.gain_margin_db >= 8.0 else "fail")


def test_a_slider_sets_its_gain_and_redraws_the_loops(page):
    """Dragging a gain's slider writes anchor · 10^p into its field and redraws the margins as it goes; letting go
    applies the value (the move follows) and re-anchors the slider. The margins shown are loop_analysis' for it."""
    key = "cascade.wrist.speed_p"
    sid, fid = "#s-" + key.replace(".", "-"), "#f-" + key.replace(".", "-")
    anchor = float(page.eval_on_selector(sid, "e => e.dataset.anchor"))
    assert anchor == float(page.input_value(fid)) > 0
    n = int(page.evaluate("studio.analyses"))
    for p in ("0.1", "0.2", "0.3"):  # a drag: input events only
        page.eval_on_selector(sid, f"e => {{ e.value = '{p}'; e.dispatchEvent(new Event('input')); }}")
    page.wait_for_function(f"studio.analyses > {n}", timeout=30_000)
    moves = int(page.evaluate("studio.moves"))
    page.eval_on_selector(sid, "e => e.dispatchEvent(new Event('change'))")  # let go at 0.3
    want = float(f"{anchor * 10**0.3:.4g}")
    page.wait_for_function(f"document.querySelector('{sid}').dataset.anchor == '{want}'", timeout=30_000)
    assert float(page.input_value(fid)) == want
    assert page.eval_on_selector(sid, "e => e.value") == "0"  # re-anchored at the applied value
    studio = page.studio
    sc = scenario_of(studio.session, studio.tuning)
    assert sc.servo.cascade.wrist.speed_p == want
    ref = loop_analysis(sc, pose=studio.workbench.pose(studio.tuning), friction_check=False)
    shown = _margins(page)
    for name, axis in ref.axes.items():
        assert float(shown[(name, "gain_margin_db")]) == pytest.approx(axis.margins.gain_margin_db, rel=1e-8)
    page.wait_for_function(f"studio.moves > {moves}", timeout=60_000)  # the move follows the release
    _set(page, key, str(anchor))  # back to where it was, for the tests after
    assert float(page.eval_on_selector(sid, "e => e.dataset.anchor")) == anchor


def test_bad_values_are_named_beside_their_fields(page):
    before = _margins(page)
    _set(page, "cascade.shoulder.speed_p", "abc")
    assert "'abc' is not a number" in page.inner_text("#e-cascade-shoulder-speed_p")
    _set(page, "cascade.wrist.position_p", "NaN")
    assert "finite" in page.inner_text("#e-cascade-wrist-position_p")
    _set(page, "pose.wrist_deg", "400")
    assert "out of reach" in page.inner_text("#e-pose-wrist_deg")
    assert _margins(page) == before  # nothing bad was applied
    assert page.eval_on_selector("#f-pose-wrist_deg", "e => e.classList.contains('bad')")
    _set(page, "cascade.elbow.speed_i", "-3")
    assert ">= 0" in page.inner_text("#e-cascade-elbow-speed_i")
    IMAGES.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(IMAGES / "studio-bad-input.png"), full_page=True)
    # a gain that destabilises the loop: applied, the loop shown as unstable, named at the field
    _set(page, "cascade.shoulder.speed_p", "900")
    assert "unstable" in page.inner_text("#e-cascade-shoulder-speed_p")
    assert page.inner_text("#stability").startswith("UNSTABLE")
    assert set(_margins(page).values()) == {"unstable"}
    page.screenshot(path=str(IMAGES / "studio-unstable.png"), full_page=True)
    # the page keeps working: the fields put right, the loop is stable again and every error is gone
    for key, text in (("cascade.shoulder.speed_p", "80"), ("cascade.wrist.position_p", "100"),
                      ("pose.wrist_deg", "0"), ("cascade.elbow.speed_i", "800")):  # fmt: skip
        _set(page, key, text)
    assert page.inner_text("#stability").startswith("stable")
    assert page.eval_on_selector_all(".err", "els => els.map(e => e.textContent).join('')") == ""
    assert page.js_errors == [] and page.blocked == []


def test_the_saved_scenario_runs_to_the_figures_on_the_page(page):
    _set(page, "cascade.shoulder.speed_p", "95")
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=30_000)  # this tuning's move drawn
    page.fill("#save-path", "from-the-page.toml")
    page.click("#save")
    page.wait_for_function("document.getElementById('file-status').textContent.startsWith('saved')")
    path = page.folder / "from-the-page.toml"
    assert path.is_file()
    shown = page.eval_on_selector_all(
        "#move-table td[data-col=max_error]", "els => els.map(e => [e.dataset.axis, Number(e.dataset.value)])"
    )
    res = CliRunner().invoke(app, ["simulate", str(path)])
    assert res.exit_code == 0, res.output
    for axis, value in shown[:3]:
        row = re.search(rf"{axis}\s*│\s*([-0-9.e+]+) mrad", res.output)
        assert row is not None, res.output
        assert float(row.group(1)) == float(f"{value * 1e-3:.4g}")  # the page shows µrad, simulate mrad
        assert math.isfinite(value) and value > 0
    # and loaded back: the page's fields carry the saved gain
    page.fill("#load-path", str(path))
    n = int(page.evaluate("studio.analyses"))
    page.click("#load")
    page.wait_for_function(f"studio.analyses > {n}", timeout=30_000)
    assert page.input_value("#f-cascade-shoulder-speed_p") == "95"
    assert "from-the-page.toml" in page.inner_text("#scenario-name")


def test_clicking_a_workspace_cell_sets_the_pose(page):
    page.click("#workspace-show")
    page.wait_for_function("studio.workspaceDone > 0 && studio.workspaceDone === studio.workspaceSeq", timeout=30_000)
    cells = page.evaluate("studio.workspaceCells")
    assert len(cells) == 4 and all(c["stable"] for c in cells)
    # the cell elbow 120°, wrist -90° (categories from the bottom left)
    box = page.locator("#workspace .draglayer .xy .nsewdrag").bounding_box()
    n = int(page.evaluate("studio.analyses"))
    page.mouse.click(box["x"] + 0.25 * box["width"], box["y"] + 0.25 * box["height"])
    page.wait_for_function(f"studio.analyses > {n}", timeout=30_000)
    assert page.input_value("#f-pose-elbow_deg") == "120" and page.input_value("#f-pose-wrist_deg") == "-90"
    assert page.studio.tuning.elbow_deg == 120.0 and page.studio.tuning.wrist_deg == -90.0
    page.wait_for_function("studio.workspaceDone === studio.workspaceSeq", timeout=30_000)
    page.locator("#workspace").screenshot(path=str(IMAGES / "studio-workspace.png"))


def test_scope_overlays_a_pinned_tuning(page):
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=30_000)
    before = page.eval_on_selector("#move-table td[data-axis=shoulder][data-col=max_error]", "e => e.dataset.value")
    m = int(page.evaluate("studio.moves"))
    page.click("#pin")
    page.wait_for_function(f"studio.moves > {m}", timeout=30_000)
    _set(page, "cascade.shoulder.speed_p", "120")
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=30_000)
    a = page.eval_on_selector("#move-table td[data-axis=shoulder][data-col=a_max_error]", "e => e.dataset.value")
    assert a == before
    names = page.evaluate("document.getElementById('move').data.map(t => t.name)")
    assert names == ["shoulder (B)", "elbow (B)", "wrist (B)", "shoulder (A)", "elbow (A)", "wrist (A)"]
    m = int(page.evaluate("studio.moves"))
    page.check("#signal-3")  # the current command on a second chart
    page.wait_for_function(f"studio.moves > {m}", timeout=30_000)
    assert len(page.evaluate("document.getElementById('move').data")) == 12
    page.locator("#move").screenshot(path=str(IMAGES / "studio-scope.png"))


def test_wafer_view_marks_the_worst_point_and_the_band(page):
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=30_000)
    m = int(page.evaluate("studio.moveSeq"))
    page.fill("#wafer-tol", "abc")
    page.press("#wafer-tol", "Enter")
    page.wait_for_function(f"studio.moveDone > {m}", timeout=30_000)
    assert page.eval_on_selector("#wafer-tol", "e => e.classList.contains('bad')")
    assert "tolerance_um" in page.inner_text("#move-status")
    m = int(page.evaluate("studio.moveSeq"))
    page.fill("#wafer-tol", "20")
    page.press("#wafer-tol", "Enter")
    page.wait_for_function(f"studio.moveDone > {m}", timeout=30_000)
    status = page.inner_text("#wafer-status")
    assert status.startswith("worst") and ("±20 µm" in status or "outside" in status)
    names = page.evaluate("document.getElementById('wafer').data.map(t => t.name)")
    assert "handoff tolerance 20 µm" in names and any(str(n).startswith("worst") for n in names)
    view = page.studio._run(page.studio.tuning)
    worst = float(np.max(np.hypot(view.wafer_error[:, 0], view.wafer_error[:, 1]))) * 1e6
    assert float(page.eval_on_selector("#wafer-status", "e => e.dataset.worst")) == pytest.approx(worst, rel=1e-12)
    page.locator("#wafer").screenshot(path=str(IMAGES / "studio-wafer.png"))


def test_scope_tools_envelope_and_disturbance(page):
    """The scope's events, cursors, pre-trigger and Monte-Carlo band, and the disturbance steps, on the page: each
    reading equal to the studio's own for the run it shows."""
    from scaralab.studio.views import cursor_readout, trigger_window

    _set(page, "cascade.shoulder.speed_p", "400")  # the shoulder's current command reaches its limit
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=30_000)
    view = page.studio._run(page.studio.tuning)
    assert [e["kind"] for e in view.events if e["axis"] == "shoulder"] == ["current_limit"]
    assert "current_limit (shoulder)" in page.inner_text("#events")
    shapes = page.evaluate("document.getElementById('move').layout.shapes.map(s => s.x0)")
    assert view.events[0]["time"] in shapes
    # two cursors: Δt and Δy per axis as the studio reads them
    n = int(page.evaluate("studio.cursorReads"))
    page.fill("#cur1", "0.2")
    page.press("#cur1", "Enter")
    page.fill("#cur2", "0.8")
    page.press("#cur2", "Enter")
    page.wait_for_function(f"studio.cursorReads > {n} && document.getElementById('cursor-readout').dataset.dt")
    page.wait_for_function("document.querySelectorAll('#cursor-readout td[data-col=dy]').length === 3")
    want = cursor_readout(view, page.input_value("#cur-signal"), 0.2, 0.8)
    assert float(page.eval_on_selector("#cursor-readout", "e => e.dataset.dt")) == pytest.approx(0.6)
    dy = page.eval_on_selector_all("#cursor-readout td[data-col=dy]", "els => els.map(e => Number(e.dataset.value))")
    assert dy == pytest.approx([a["dy"] for a in want["axes"]], rel=1e-12)
    # the pre-trigger: the window around the first crossing of 50 µrad by the shoulder's following error
    m = int(page.evaluate("studio.moveSeq"))
    page.click("#trig-on")
    page.wait_for_function(f"studio.moveSeq > {m} && studio.moveDone === studio.moveSeq", timeout=30_000)
    w = trigger_window(view, page.input_value("#trig-signal"), "shoulder", 50.0, 0.05, 0.2)
    assert w["crossing_s"] is not None
    assert float(page.eval_on_selector("#trig-status", "e => e.dataset.crossing")) == pytest.approx(w["crossing_s"])
    rng = page.evaluate("document.getElementById('move').layout.xaxis.range")
    assert rng == pytest.approx([w["start_s"], w["end_s"]])
    m = int(page.evaluate("studio.moveSeq"))
    page.click("#trig-off")
    page.wait_for_function(f"studio.moveSeq > {m} && studio.moveDone === studio.moveSeq", timeout=30_000)
    # the Monte-Carlo band
    m = int(page.evaluate("studio.moveSeq"))
    page.check("#envelope")
    page.wait_for_function(f"studio.moveSeq > {m} && studio.moveDone === studio.moveSeq", timeout=60_000)
    assert page.inner_text("#envelope-status").startswith("4 runs")
    fills = page.evaluate("document.getElementById('move').data.filter(t => t.fill === 'tonexty').length")
    assert fills == 3 * len(page.evaluate("studio.signals"))
    page.locator("#move").screenshot(path=str(IMAGES / "studio-scope-tools.png"))
    m = int(page.evaluate("studio.moveSeq"))
    page.uncheck("#envelope")
    page.wait_for_function(f"studio.moveSeq > {m} && studio.moveDone === studio.moveSeq", timeout=30_000)
    _set(page, "cascade.shoulder.speed_p", "120")  # back to the scope test's gain for the tuner's test
    page.wait_for_function("studio.moveDone === studio.moveSeq", timeout=60_000)
    # the disturbance steps and the coupling
    page.click("#dist-show")
    page.wait_for_function("studio.distDone > 0 && studio.distDone === studio.distSeq", timeout=60_000)
    js = "els => els.map(e => Number(e.dataset.value))"
    shown = page.eval_on_selector_all("#dist-table td[data-col=peak_urad]", js)
    dist = page.studio._last(page.studio._disturbances, page.studio.tuning, None)
    assert shown == pytest.approx([float(np.max(np.abs(dist.response[j][:, j]))) * 1e6 for j in range(3)], rel=1e-12)
    assert len(page.evaluate("document.getElementById('disturbance').data")) == 9 + 6
    page.locator("#disturbance").screenshot(path=str(IMAGES / "studio-disturbance.png"))
    assert page.js_errors == [] and page.blocked == []


def test_the_tuner_runs_from_the_page(page):
    page.click("#tune")
    page.wait_for_function("studio.tuned === 1", timeout=60_000)
    assert any(t.startswith("tuning:") for t in page.evaluate("studio.tuneLog"))
    assert page.inner_text("#tune-status").startswith("tuned in")
    assert page.eval_on_selector_all("#tune-table tr:has(td)", "rows => rows.length") == 4
    tuned = page.studio._tune["result"]
    n = int(page.evaluate("studio.analyses"))
    page.click("#tune-apply")
    page.wait_for_function(f"studio.analyses > {n}", timeout=30_000)
    assert float(page.input_value("#f-cascade-shoulder-speed_p")) == tuned.cascade.shoulder.speed_p
    assert page.studio.tuning.servo == tuned
    # again with the certificate: the exact loop analysis at every plant and between, shown per axis with pass/fail
    page.check("#tune-certify")
    page.click("#tune")
    page.wait_for_function("studio.tuned === 2", timeout=120_000)
    cert = page.studio._tune["summary"]["certificate"]
    assert cert is not None and cert["plants_checked"] == 4 and cert["between_grid_points"] >= 1
    assert cert["passed"] == (not cert["failures"] and not cert["unstable"])
    status = page.inner_text("#tune-status")
    assert ("certificate PASSED" if cert["passed"] else "certificate FAILED") in status
    shown = page.eval_on_selector_all("#tune-table td[data-certified]", "tds => tds.map(t => t.textContent)")
    assert len(shown) == 4
    for text, axis in zip(shown, cert["axes"]):
        assert text.startswith(f"{axis['gain_margin_db']:.2f} / {axis['phase_margin_deg']:.2f} / ")
    page.uncheck("#tune-certify")
    page.locator("#tune-table").screenshot(path=str(IMAGES / "studio-tuner.png"))
