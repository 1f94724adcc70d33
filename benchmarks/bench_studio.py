"""The studio's redraw, measured in the browser: from a gain change in a field to the margins and the Bode plot
redrawn (issue 25: target < 100 ms for the three rotary axes).

The page (``scaralab studio --no-browser`` on the built-in paper scenario, started in a process of its own as a user
starts it: the shoulder 0 → 180° move, Table 2's cascade) in headless Chromium (the system's, driven by Playwright's
client, as tests/test_studio_browser.py drives it). Per rotary axis its speed P is changed ``N_CHANGES`` times
(alternating between two values, at the move's start pose; one warm-up change first, the changes ``IDLE_MS`` apart
as a user's are, the driver polling the page every ``POLL_MS``); each time the page's own clock
(``performance.now()`` in studio.js) runs from the field's change event to the frame after Plotly has redrawn the
Bode plot, the margins table redrawn before it: the request, the server's loop computation (the studio's path,
``server_ms``), the JSON, the table and the plot. The simulated move that follows each redraw is waited for before
the next change (it is not part of the redraw).
Reference in the same process, for a ratio that travels between machines: one ``scaralab.loop_analysis`` of the same
tuning at the same pose (``friction_check=False``, as the page), the exact analysis the page's margins equal.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
AXES = ("shoulder", "elbow", "wrist")
N_CHANGES = 20
TARGET_S = 0.100
IDLE_MS = 300
POLL_MS = 50


def _stats(values: list[float]) -> dict:
    return {"median_s": statistics.median(values), "min_s": min(values), "max_s": max(values), "n": len(values)}


class _Server:
    """``scaralab studio --no-browser`` in a process of its own, as a user starts it (the benchmark's browser driver
    shares no interpreter with it); ``url`` once it listens."""

    def __init__(self):
        import socket
        import subprocess

        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        env = {**os.environ, "PYTHONPATH": str(HERE.parent / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.log = tempfile.TemporaryFile()  # a file, not a pipe: a full pipe would stall the server
        self.proc = subprocess.Popen([sys.executable, "-m", "scaralab", "studio", "--no-browser", "--port", str(port)],
                                     env=env, stdout=subprocess.DEVNULL, stderr=self.log)  # fmt: skip
        self.url = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + 120.0
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                    return
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    self.log.seek(0)
                    raise RuntimeError("scaralab studio did not start: " + self.log.read().decode()[-2000:])
                time.sleep(0.2)

    def shutdown(self):
        self.proc.terminate()
        self.proc.wait(timeout=30)
        self.log.close()


def run() -> dict:
    from playwright.sync_api import sync_playwright

    from scaralab.analysis.loops import loop_analysis
    from scaralab.studio import Studio, scenario_of
    from scaralab.studio.headless import CHROMIUM_ARGS

    studio = Studio(folder=Path(tempfile.mkdtemp()))  # the reference's tuning (the page's server runs apart)
    server = _Server()
    profile = tempfile.mkdtemp(prefix="scaralab-chromium-")
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    results: dict = {}
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                profile, executable_path=chromium, headless=True, args=list(CHROMIUM_ARGS),
                viewport={"width": 1400, "height": 1000},
            )  # fmt: skip
            pg = ctx.pages[0] if ctx.pages else ctx.new_page()
            pg.goto(server.url)
            pg.wait_for_function("studio.analyses >= 1 && studio.moveDone === studio.moveSeq", timeout=300_000)

            def change(key: str, text: str) -> dict:
                pg.wait_for_timeout(IDLE_MS)
                n = int(pg.evaluate("studio.analyses"))
                sel = "#f-" + key.replace(".", "-")
                pg.fill(sel, text)
                pg.press(sel, "Enter")
                pg.wait_for_function(
                    f"studio.analyses > {n} && studio.moveDone === studio.moveSeq", timeout=60_000, polling=POLL_MS
                )
                return pg.evaluate("studio.timings[studio.timings.length - 1]")

            for axis in AXES:
                key = f"cascade.{axis}.speed_p"
                change(key, "81")  # warm-up
                page_s, parts = [], {"server": [], "answer": [], "request": [], "table": [], "plot": []}
                for k in range(N_CHANGES):
                    t = change(key, "82" if k % 2 == 0 else "80")
                    page_s.append(t["ms"] / 1e3)
                    for part, values in parts.items():
                        values.append(t[f"{part}_ms"] / 1e3)
                passed = statistics.median(page_s) < TARGET_S
                # server: the loop computation; request: from the change to the answer parsed (server included);
                # table: the margins table; plot: Plotly's redraw of the Bode plot to the next frame
                results[axis] = {**_stats(page_s), **{p: _stats(v) for p, v in parts.items()}, "pass": passed}
            ctx.close()
        ref = []
        sc = scenario_of(studio.session, studio.tuning)
        q = studio.workbench.pose(studio.tuning)
        for _ in range(5):
            t0 = time.perf_counter()
            loop_analysis(sc, pose=q, friction_check=False)
            ref.append(time.perf_counter() - t0)
        results["reference_loop_analysis"] = _stats(ref)
    finally:
        server.shutdown()
        shutil.rmtree(profile, ignore_errors=True)
    ref_median = results["reference_loop_analysis"]["median_s"]
    for axis in AXES:
        results[axis]["ratio_to_loop_analysis"] = results[axis]["median_s"] / ref_median
    return {
        "load_average_1min_at_end": os.getloadavg()[0],
        "benchmark": "studio redraw: gain change → margins and Bode redrawn, measured in headless Chromium",
        "target_s": TARGET_S,
        "changes_per_axis": N_CHANGES,
        "results": results,
        "pass": all(results[a]["pass"] for a in AXES),
    }


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    from run_all import main

    sys.exit(main(["studio"]))
