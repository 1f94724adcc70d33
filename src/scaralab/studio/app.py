"""The studio's requests and answers, apart from HTTP: :class:`Studio` holds the session, its workbench and the
current tuning, and answers each request of the page (:meth:`Studio.handle`) with JSON, a file or an error naming
what is wrong. One studio is one user's page on loopback: the current tuning is the state, changed only through
:meth:`Studio.handle`, under a lock."""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ..tuning.spec import TuningSpec
from .engine import ENVELOPE_DRAWS, MoveView, Workbench
from .model import Session, apply_inputs, default_session, initial_tuning, save_tuning, session_from_file
from .views import (
    HANDOFF_TOLERANCE_UM,
    bode_figure,
    cursor_readout,
    disturbance_json,
    fields_json,
    loops_json,
    move_json,
    number,
    workspace_json,
)

__all__ = ["Studio", "Answer", "STATIC_FILES"]

#: The page's own files (package data beside this module) and their content types.
STATIC_FILES = {
    "index.html": "text/html; charset=utf-8",
    "studio.js": "text/javascript; charset=utf-8",
    "studio.css": "text/css; charset=utf-8",
}

Answer = tuple[int, str, bytes]


def _json(status: int, data: Any) -> Answer:
    return status, "application/json; charset=utf-8", json.dumps(data, allow_nan=False).encode("utf-8")


def _plotly_js() -> bytes:
    """Plotly.js as the ``plotly`` package bundles it (the page loads nothing from the network)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().encode("utf-8")


def _certificate_json(cert) -> dict[str, Any] | None:
    """A tuning's certificate (:class:`scaralab.tuning.tune.Certificate`) for the page: pass/fail, what was
    checked, the worst margins per axis and what failed (None: not certified)."""
    if cert is None:
        return None

    def value(table: dict, name: str, scale: float = 1.0):
        return None if table.get(name) is None else number(scale * table[name])

    return {
        "passed": bool(cert.passed),
        "plants_checked": int(cert.plants_checked),
        "between_grid_points": int(cert.between_grid_points),
        "axes": [
            {
                "axis": name,
                "gain_margin_db": value(cert.min_gain_margin_db, name),
                "phase_margin_deg": value(cert.min_phase_margin_deg, name),
                "delay_margin_ms": value(cert.min_delay_margin_s, name, 1e3),
                "peak_sensitivity": value(cert.max_peak_sensitivity, name),
            }
            for name in JOINT_NAMES
            if name in cert.min_gain_margin_db
        ],
        "unstable": list(cert.unstable),
        "failures": list(cert.failures),
        "seconds": float(cert.wall_s),
    }


class Studio:
    """One studio: the session (None: the built-in paper scenario), the margins' spec, the working folder that
    relative save and load paths start from, and the Monte-Carlo envelope's number of runs."""

    def __init__(self, session: Session | None = None, *, spec: TuningSpec | None = None, folder: Path | None = None,
                 envelope_draws: int = ENVELOPE_DRAWS):  # fmt: skip
        self.folder = Path.cwd() if folder is None else Path(folder)
        self.envelope_draws = envelope_draws
        self.spec = spec
        self._lock = threading.Lock()
        self._plotly: bytes | None = None
        self._open(default_session() if session is None else session)

    def _open(self, session: Session) -> None:
        tuning = initial_tuning(session)
        self.session, self.workbench, self.tuning = session, Workbench(session, self.spec), tuning
        self._moves: dict[str, MoveView] = {}
        self._envelopes: dict[str, Any] = {}
        self._disturbances: dict[str, Any] = {}
        self._pinned: tuple | None = None
        self._tune: dict[str, Any] = {}

    # ----------------------------------------------------------------------------------------- answers

    def state(self) -> dict[str, Any]:
        """The session, the law, its fields with their current values, and the spec the margins are judged by."""
        spec = [
            {
                "name": name,
                "min_gain_margin_db": s.min_gain_margin_db,
                "min_phase_margin_deg": s.min_phase_margin_deg,
                "min_delay_margin_ms": s.min_delay_margin_s * 1e3,
                "max_peak_sensitivity": s.max_peak_sensitivity,
            }
            for name, s in zip(("shoulder", "elbow", "wrist", "z"), self.workbench.spec.as_tuple())
        ]
        src = self.session.source
        return {
            "name": self.session.name,
            "source": None if src is None else str(src),
            "law": self.tuning.servo.law,
            "title": self.tuning.servo.control_law.title,
            "fields": fields_json(self.tuning),
            "spec": spec,
        }

    def analyze(self, values: dict[str, Any], changed: str | None = None) -> dict[str, Any]:
        """Apply the page's field texts and answer the loops at the pose: margins, Bode figure, field errors. A
        value that makes the closed loop unstable is applied (the page shows the unstable loop) and named at its
        field (``changed``: the field the user edited last)."""
        start = time.perf_counter()
        with self._lock:
            applied = apply_inputs(self.session, self.tuning, values)
            self.tuning = applied.tuning
            tuning = self.tuning
        view = self.workbench.loops(tuning)
        errors = dict(applied.errors)
        if not view.stable and changed and changed not in errors:
            errors[changed] = (
                f"with this value the closed loop is unstable (largest pole |z| = {view.spectral_radius:.4f} > 1): "
                "its margins describe no stable loop"
            )
        out = {
            "errors": errors,
            "fields": fields_json(tuning),
            "loops": loops_json(view),
            "bode": bode_figure(view),
        }
        out["seconds"] = time.perf_counter() - start  # the whole answer but its JSON (the benchmark's breakdown)
        return out

    def _run(self, tuning) -> MoveView:
        key = self.workbench.scenario_text(tuning)
        with self._lock:
            hit = self._moves.get(key)
        if hit is None:
            hit = self.workbench.move(tuning)
            with self._lock:
                self._moves = {key: hit}  # the last run only (tuning A's is kept apart)
        return hit

    def _last(self, store: dict, tuning, compute):
        """``compute(tuning)``, kept for the last tuning asked (its scenario file's text the key)."""
        key = self.workbench.scenario_text(tuning)
        with self._lock:
            hit = store.get(key)
        if hit is None:
            hit = compute(tuning)
            with self._lock:
                store.clear()
                store[key] = hit
        return hit

    def move(self, signals=None, tolerance_um: float = HANDOFF_TOLERANCE_UM, *, envelope: bool = False,
             trigger: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
        """The scenario's move simulated with the current tuning (B), and tuning A's beside it where one is pinned;
        ``signals``: the scope's (default the following error); ``tolerance_um``: the wafer view's handoff band;
        ``envelope``: with the Monte-Carlo band (:meth:`Workbench.envelope`); ``trigger``: the pre-trigger's window
        (:func:`scaralab.studio.views.trigger_window`'s signal, axis, threshold, pre_s, post_s)."""
        tuning = self.tuning
        view = self._run(tuning)
        pinned = None if self._pinned is None else self._pinned[1]
        env, env_error = None, None
        if envelope:
            try:
                env = self._last(self._envelopes, tuning, lambda t: self.workbench.envelope(t, self.envelope_draws))
            except ValueError as exc:  # every draw diverged: the move is still shown, the reason beside the box
                env_error = str(exc)
        out = move_json(view, signals=signals, pinned=pinned, tolerance_um=tolerance_um, envelope=env,
                        trigger=trigger)  # fmt: skip
        out["envelope_error"] = env_error
        return out

    def cursors(self, signal: str, t1, t2) -> dict[str, Any]:
        """The scope's cursor readout (:func:`scaralab.studio.views.cursor_readout`) on the current tuning's run."""
        return cursor_readout(self._run(self.tuning), signal, t1, t2)

    def disturbance(self) -> dict[str, Any]:
        """The disturbance steps and the axis-to-axis coupling of the current tuning (:meth:`Workbench.disturbance`)."""
        return disturbance_json(self._last(self._disturbances, self.tuning, self.workbench.disturbance))

    def pin(self) -> dict[str, Any]:
        """Keep the current tuning and its run as tuning A (the scope overlays it on every later run, B)."""
        tuning = self.tuning
        self._pinned = (tuning, self._run(tuning))
        return {"pinned": True}

    def unpin(self) -> dict[str, Any]:
        self._pinned = None
        return {"pinned": False}

    def workspace(self) -> dict[str, Any]:
        """The worst margins of the current gains over the spec's plant set (the heat map)."""
        view = self.workbench.workspace(self.tuning)
        gm = min(s.min_gain_margin_db for s in self.workbench.spec.as_tuple()[:3])
        return workspace_json(view, min_gain_margin_db=gm)

    # ----------------------------------------------------------------------------------------- the tuner

    def tune_start(self, certify: bool = False) -> dict[str, Any]:
        """Start ``scaralab.tune`` of the current tuning's scenario to the spec on a background thread (one at a
        time); ``certify``: with its certificate, as ``scaralab tune`` gives it (the exact loop analysis at every
        plant of the set and between its grid points: about as long as the search again); its progress is
        :meth:`tune_status`'s."""
        with self._lock:
            if self._tune.get("running"):
                return self.tune_status()
            before = self.tuning
            self._tune = {"running": True, "stage": "starting", "done": 0, "total": 0, "error": None,
                          "started": time.perf_counter(), "before": before, "result": None,
                          "certify": bool(certify)}  # fmt: skip
        threading.Thread(target=self._tune_run, args=(before, bool(certify)), name="scaralab-studio-tune",
                         daemon=True).start()  # fmt: skip
        return self.tune_status()

    def _tune_run(self, before, certify: bool = False) -> None:
        from ..tuning import tune

        def progress(stage: str, done: int, total: int) -> None:
            with self._lock:
                self._tune.update(stage=stage, done=done, total=total)

        try:
            # the certificate in this process (workers=1): forking the studio's threaded server is not safe
            result = tune(self.workbench.scenario(before), self.workbench.spec, certify_result=certify,
                          progress=progress, workers=1)  # fmt: skip
            after = dataclasses.replace(before, servo=result.config)
            summary = {
                "before": loops_json(self.workbench.loops(before)),
                "after": loops_json(self.workbench.loops(after)),
                "binding": [
                    {
                        "axis": b.axis,
                        "constraint": b.constraint,
                        "value": number(b.value),
                        "limit": number(b.limit),
                        "plant": b.plant,
                    }
                    for b in result.binding
                ],  # fmt: skip
                "evaluations": result.evaluations,
                "plants": len(result.plants),
                "certificate": _certificate_json(result.certificate),
                "worst": [
                    {
                        "axis": name,
                        "gain_margin_db": number(np.min(result.metrics.gm_db[:, j])),
                        "phase_margin_deg": number(np.min(result.metrics.pm_deg[:, j])),
                        "peak_sensitivity": number(np.max(result.metrics.ms[:, j])),
                    }
                    for j, name in enumerate(JOINT_NAMES)
                ],  # fmt: skip
            }
            with self._lock:
                self._tune.update(running=False, stage="done", result=result.config, summary=summary,
                                  seconds=time.perf_counter() - self._tune["started"])  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - any failure of the run is reported to the page, named
            with self._lock:
                self._tune.update(running=False, stage="failed", error=f"{type(exc).__name__}: {exc}",
                                  seconds=time.perf_counter() - self._tune["started"])  # fmt: skip

    def tune_status(self) -> dict[str, Any]:
        """The tuner's stage, its count (plants built, candidates evaluated), the time so far, and when done the
        margins before and after at the pose, the worst over the plant set and the binding constraints."""
        with self._lock:
            job = dict(self._tune)
        if not job:
            return {"running": False, "stage": None}
        out = {k: job.get(k) for k in ("running", "stage", "done", "total", "error", "certify")}
        out["seconds"] = job.get("seconds", time.perf_counter() - job["started"])
        if job.get("summary") is not None:
            out.update(job["summary"])
        return out

    def tune_apply(self) -> dict[str, Any]:
        """Put the tuned gains into the current tuning (the pose and payload as they are now)."""
        with self._lock:
            config = self._tune.get("result")
            if config is None:
                raise ValueError("no tuning to apply: run the tuner first")
            self.tuning = dataclasses.replace(self.tuning, servo=config)
        return self.state()

    def save(self, path: str) -> dict[str, Any]:
        """Write the current tuning as a scenario file (relative paths from the studio's folder)."""
        target = Path(path).expanduser()
        target = target if target.is_absolute() else self.folder / target
        written = save_tuning(self.session, self.tuning, target)
        return {"path": str(written)}

    def load(self, path: str) -> dict[str, Any]:
        """Open the scenario file ``path`` (the session and the tuning it starts with)."""
        source = Path(path).expanduser()
        source = source if source.is_absolute() else self.folder / source
        session = session_from_file(source)
        with self._lock:
            self._open(session)
        return self.state()

    # ----------------------------------------------------------------------------------------- requests

    def handle(self, method: str, path: str, body: bytes = b"") -> Answer:
        """One request → (status, content type, body). A refused request is a 4xx JSON ``{"error": reason}``."""
        route = path.split("?", 1)[0]
        try:
            if method == "GET":
                if route in ("/", "/index.html"):
                    return self._static("index.html")
                if route.startswith("/static/"):
                    name = route.removeprefix("/static/")
                    if name == "plotly.min.js":
                        if self._plotly is None:
                            self._plotly = _plotly_js()
                        return 200, "text/javascript; charset=utf-8", self._plotly
                    if name in STATIC_FILES:
                        return self._static(name)
                if route == "/favicon.ico":
                    return 204, "image/x-icon", b""
                if route == "/api/state":
                    return _json(200, self.state())
                if route == "/api/scenario.toml":
                    return 200, "application/toml; charset=utf-8", self.workbench.scenario_text(self.tuning).encode()
                return _json(404, {"error": f"{route}: no such page"})
            if method == "POST":
                data = json.loads(body.decode("utf-8") or "{}") if body else {}
                if not isinstance(data, dict):
                    return _json(400, {"error": "the request must be a JSON object"})
                if route == "/api/analyze":
                    values = data.get("values", {})
                    if not isinstance(values, dict):
                        return _json(400, {"error": "values: must be an object of field key → text"})
                    return _json(200, self.analyze(values, data.get("changed")))
                if route == "/api/move":
                    signals = data.get("signals")
                    if signals is not None and not (
                        isinstance(signals, list) and all(isinstance(x, str) for x in signals)
                    ):
                        return _json(400, {"error": "signals: must be a list of signal names"})
                    tol = data.get("tolerance_um", HANDOFF_TOLERANCE_UM)
                    if isinstance(tol, bool) or not isinstance(tol, (int, float, str)):
                        return _json(400, {"error": "tolerance_um: must be a number [µm]"})
                    try:
                        tol = float(tol)
                    except ValueError:
                        return _json(422, {"error": f"tolerance_um = {tol!r}: not a number [µm]"})
                    trigger = data.get("trigger")
                    if trigger is not None:
                        keys = {"signal", "axis", "threshold", "pre_s", "post_s"}
                        if not (isinstance(trigger, dict) and set(trigger) == keys):
                            return _json(400, {"error": f"trigger: must be an object of {', '.join(sorted(keys))}"})
                    return _json(200, self.move(signals, tol, envelope=bool(data.get("envelope")), trigger=trigger))
                if route == "/api/cursors":
                    return _json(200, self.cursors(data.get("signal"), data.get("t1"), data.get("t2")))
                if route == "/api/disturbance":
                    return _json(200, self.disturbance())
                if route == "/api/tune":
                    certify = data.get("certify", False)
                    if not isinstance(certify, bool):
                        return _json(400, {"error": f"certify = {certify!r}: must be true or false"})
                    return _json(200, self.tune_start(certify=certify))
                if route == "/api/tune/status":
                    return _json(200, self.tune_status())
                if route == "/api/tune/apply":
                    return _json(200, self.tune_apply())
                if route == "/api/pin":
                    return _json(200, self.pin())
                if route == "/api/unpin":
                    return _json(200, self.unpin())
                if route == "/api/workspace":
                    return _json(200, self.workspace())
                if route in ("/api/save", "/api/load"):
                    path_ = data.get("path")
                    if not isinstance(path_, str) or not path_.strip():
                        return _json(400, {"error": "path: a file name is needed"})
                    return _json(200, (self.save if route == "/api/save" else self.load)(path_.strip()))
                return _json(404, {"error": f"{route}: no such request"})
            return _json(405, {"error": f"{method}: not allowed"})
        except json.JSONDecodeError as exc:
            return _json(400, {"error": f"the request is not JSON: {exc}"})
        except (ScaralabError, OSError, ValueError) as exc:
            return _json(422, {"error": str(exc)})

    def _static(self, name: str) -> Answer:
        text = resources.files(__package__).joinpath("static", name).read_bytes()
        return 200, STATIC_FILES[name], text
