// scaralab studio: the page's wiring. Every number comes from the server (scaralab.studio.app.Studio); the plots are
// drawn by Plotly.react from the figures the server builds. window.studio keeps the redraw timings (the benchmark
// and the browser tests read them).
"use strict";
const studio = {
  timings: [], analyses: 0, moves: 0, seq: 0, moveSeq: 0, moveDone: 0, fields: [],
  workspaceOn: false, workspaceSeq: 0, workspaceDone: 0,
  distOn: false, distSeq: 0, distDone: 0, envelope: false, trigger: null, cursors: [null, null], clickNext: 0,
  moveShapes: [], cursorReads: 0,
};
window.studio = studio;

const COLS = [
  ["gain_margin_db", "GM [dB]"], ["phase_margin_deg", "PM [deg]"], ["delay_margin_ms", "delay margin [ms]"],
  ["peak_sensitivity", "M_s"], ["crossover_hz", "crossover [Hz]"],
];
const AXES = ["shoulder", "elbow", "wrist", "z"];

async function api(path, body) {
  const opts = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const r = await fetch(path, opts);
  const data = await r.json();
  if (!r.ok) throw new Error(data.error || r.statusText);
  return data;
}

function idOf(key) { return key.replace(/\./g, "-"); }
function text(v) { return v === null || v === undefined ? "" : String(v); }

// A gain's slider: a decade either way of the value it was last set to (its anchor), on a log scale, the position
// p in [-1, 1] giving anchor · 10^p. Dragging writes the value into the field and redraws the loops (margins and
// Bode) as it goes, one request at a time (the latest position wins); letting go applies it as a typed value does
// (the move and the other views follow) and makes it the new anchor. Only a positive, non-integer gain has one.
const SLIDER_DECADES = 1;
const slide = { busy: false, pending: null, active: null };

function hasSlider(f) { return f.axis !== null && !f.integer && typeof f.value === "number" && f.value > 0; }

function sliderValue(el) {
  return Number((Number(el.dataset.anchor) * Math.pow(10, SLIDER_DECADES * Number(el.value))).toPrecision(4));
}

function anchorSlider(key, value) {
  const el = document.getElementById("s-" + idOf(key));
  if (!el || slide.active === key) return;
  if (typeof value === "number" && value > 0) { el.dataset.anchor = String(value); el.value = "0"; el.disabled = false; }
  else el.disabled = true;
}

async function slideTo(key) {
  if (slide.busy) { slide.pending = key; return; }
  slide.busy = true;
  try { await analyze(key, { loopsOnly: true }); } finally { slide.busy = false; }
  if (slide.pending !== null) { const k = slide.pending; slide.pending = null; slideTo(k); }
}

function slider(f, field) {
  const el = document.createElement("input");
  el.type = "range"; el.min = "-1"; el.max = "1"; el.step = "0.01"; el.value = "0";
  el.id = "s-" + idOf(f.key); el.className = "slider"; el.dataset.anchor = String(f.value);
  el.setAttribute("aria-label", f.key + " slider");
  el.title = f.key + ": " + SLIDER_DECADES + " decade either way of the value it was set to";
  el.addEventListener("input", () => {
    slide.active = f.key;
    field.value = String(sliderValue(el));
    slideTo(f.key);
  });
  el.addEventListener("change", async () => {
    const v = String(sliderValue(el));
    slide.active = f.key;
    slide.pending = null;
    while (slide.busy) await new Promise((done) => setTimeout(done, 10)); // the drag's last request first
    field.value = v;
    slide.active = null;
    await analyze(f.key);
    anchorSlider(f.key, Number(field.value));
  });
  return el;
}

function input(f) {
  const el = document.createElement("input");
  el.type = "text"; el.id = "f-" + idOf(f.key); el.dataset.key = f.key; el.value = text(f.value);
  el.title = f.key + (f.unit ? " [" + f.unit + "]" : "");
  el.addEventListener("change", () => analyze(f.key));
  const err = document.createElement("span");
  err.className = "err"; err.id = "e-" + idOf(f.key);
  const wrap = document.createElement("div");
  wrap.append(el);
  if (hasSlider(f)) wrap.append(slider(f, el));
  wrap.append(err);
  return wrap;
}

function buildForm(state) {
  studio.fields = state.fields;
  document.getElementById("scenario-name").textContent = "scenario: " + state.name + (state.source ? " (" + state.source + ")" : " (built in)");
  document.getElementById("law").textContent = "law: " + state.law + " — " + state.title;
  const pose = document.getElementById("pose"), form = document.getElementById("fields");
  pose.replaceChildren(); form.replaceChildren();
  const pt = document.createElement("table");
  for (const f of state.fields.filter((f) => f.axis === null)) {
    const tr = pt.insertRow();
    tr.insertCell().outerHTML = "<th>" + f.label + " <span class=unit>[" + f.unit + "]</span></th>";
    tr.insertCell().append(input(f));
  }
  pose.append(pt);
  const table = document.createElement("table");
  const head = table.createTHead().insertRow();
  head.innerHTML = "<th>parameter</th>" + AXES.map((a) => "<th>" + a + "</th>").join("");
  const rows = new Map();
  for (const f of state.fields.filter((f) => f.axis !== null)) {
    const group = f.key.split(".")[0], name = f.key.split(".")[2], rk = group + "." + name;
    if (!rows.has(rk)) {
      const tr = table.insertRow();
      tr.insertCell().outerHTML = "<th>" + (group === "cascade" ? "" : group + " ") + f.label + "</th>";
      rows.set(rk, { tr, cells: {} });
      for (const a of AXES) rows.get(rk).cells[a] = tr.insertCell();
    }
    const row = rows.get(rk);
    row.cells[f.axis].append(input(f));
    if (f.axis === "shoulder" && f.unit) row.tr.cells[0].innerHTML += " <span class=unit>[" + f.unit + "]</span>";
  }
  form.append(table);
  const spec = state.spec[0];
  document.getElementById("spec").textContent = "pass: GM ≥ " + spec.min_gain_margin_db + " dB, PM ≥ " +
    spec.min_phase_margin_deg + "°, delay margin ≥ " + spec.min_delay_margin_ms + " ms, M_s ≤ " + spec.max_peak_sensitivity;
}

function values() {
  const out = {};
  for (const el of document.querySelectorAll("input[data-key]")) out[el.dataset.key] = el.value;
  return out;
}

function fmt(v, col) {
  if (v === null) return "—";
  if (v === "inf") return "∞";
  const digits = col === "delay_margin_ms" || col === "peak_sensitivity" ? 3 : 2;
  return Number(v).toFixed(digits);
}

function showErrors(errors, fields) {
  const byKey = new Map(fields.map((f) => [f.key, f]));
  for (const el of document.querySelectorAll("input[data-key]")) {
    const key = el.dataset.key, msg = errors[key], err = document.getElementById("e-" + idOf(key));
    err.textContent = msg || "";
    el.classList.toggle("bad", !!msg);
    if (!msg && byKey.has(key) && slide.active !== key) { // a slider being dragged keeps its field's latest text
      const v = byKey.get(key).value;
      if (Number(el.value) !== v && !(v === null && el.value.trim() === "")) el.value = text(v);
      anchorSlider(key, v);
    }
  }
}

function showLoops(loops) {
  const banner = document.getElementById("stability");
  const r = loops.spectral_radius.toFixed(4);
  banner.className = "banner " + (loops.stable ? "stable" : "unstable");
  banner.textContent = loops.stable
    ? "stable: every closed-loop pole inside the unit circle (largest |z| = " + r + ")"
    : "UNSTABLE: a closed-loop pole outside the unit circle (|z| = " + r + "); the loop has no margins";
  const t = document.getElementById("margins");
  t.replaceChildren();
  t.createTHead().insertRow().innerHTML = "<th>axis</th>" + COLS.map((c) => "<th>" + c[1] + "</th>").join("");
  for (const a of loops.axes) {
    const tr = t.insertRow();
    tr.insertCell().outerHTML = "<th>" + a.name + "</th>";
    for (const [col] of COLS) {
      const td = tr.insertCell();
      td.dataset.axis = a.name; td.dataset.col = col;
      if (!loops.stable) { td.textContent = "unstable"; td.className = "unstable"; continue; }
      td.dataset.value = a[col] === null ? "nan" : String(a[col]);
      td.textContent = fmt(a[col], col);
      if (col in a.passes) td.className = a.passes[col] ? "pass" : "fail";
    }
  }
}

// The Bode plot after a gain change: where the layout is the one drawn (the axes' ranges fixed, the same traces),
// only the curves' y values are replaced, through Plotly.animate with no redraw of the axes (Plotly's fast path for
// scatter traces, a third of Plotly.react's time: benchmarks/bench_studio.py); any other change goes through
// Plotly.react. The zoom the user set is kept either way. Every curve is passed, changed or not: Plotly.animate
// drops from the plot the curves of a subplot it is not given (tests/test_studio_browser.py counts them).
async function drawBode(fig) {
  const div = document.getElementById("bode");
  for (const d of fig.data) d.x = fig.x; // the frequencies, sent once for every trace
  const key = JSON.stringify(fig.layout) + "|" + fig.data.map((d) => d.name + d.xaxis + d.yaxis + d.x.length).join();
  if (studio.bodeKey === key && div.data && div.data.length === fig.data.length) {
    await Plotly.animate(div, { data: fig.data.map((d) => ({ y: d.y })), traces: fig.data.map((_, i) => i) },
      { transition: { duration: 0 }, frame: { duration: 0, redraw: false }, mode: "immediate" });
    return;
  }
  await Plotly.react(div, fig.data, fig.layout, { displaylogo: false, responsive: true });
  studio.bodeKey = key;
}

async function analyze(changed, opts) {
  const loopsOnly = !!(opts && opts.loopsOnly); // a slider being dragged: the loops only, the move when let go
  const t0 = performance.now();
  const seq = ++studio.seq;
  let r;
  try {
    r = await api("/api/analyze", { values: values(), changed: changed || null });
  } catch (e) {
    document.getElementById("stability").textContent = "error: " + e.message;
    return;
  }
  if (seq !== studio.seq) return; // a newer change is on its way
  const t1 = performance.now();
  showErrors(r.errors, r.fields);
  showLoops(r.loops);
  const t2 = performance.now();
  await drawBode(r.bode);
  await new Promise((done) => requestAnimationFrame(() => done()));
  const t3 = performance.now();
  studio.timings.push({
    changed: changed || null, ms: t3 - t0, server_ms: r.loops.seconds * 1000, answer_ms: r.seconds * 1000,
    request_ms: t1 - t0,
    table_ms: t2 - t1, plot_ms: t3 - t2,
  });
  studio.analyses += 1;
  document.body.dataset.analyses = String(studio.analyses);
  if (loopsOnly) return;
  move();
  if (studio.workspaceOn) workspace();
  if (studio.distOn) disturbance();
}

async function disturbance() {
  const seq = ++studio.distSeq;
  const status = document.getElementById("dist-status");
  status.className = "status busy"; status.textContent = "simulating the steps…";
  let r;
  try {
    r = await api("/api/disturbance", {});
  } catch (e) {
    status.className = "status"; status.textContent = "error: " + e.message;
    studio.distDone = seq;
    return;
  }
  if (seq !== studio.distSeq) return;
  const t = document.getElementById("dist-table");
  t.replaceChildren();
  t.createTHead().insertRow().innerHTML = "<th>step on</th><th>step [N·m]</th><th>peak deviation [µrad]</th>" +
    "<th>[µrad/(N·m)]</th><th>largest on another axis [µrad]</th><th>peak coupling to the others</th>";
  for (const s of r.steps) {
    const tr = t.insertRow();
    tr.insertCell().outerHTML = "<th>" + s.axis + "</th>";
    tr.insertCell().textContent = s.step_nm.toPrecision(3);
    const td = tr.insertCell(); td.dataset.axis = s.axis; td.dataset.col = "peak_urad"; td.dataset.value = String(s.peak_urad);
    td.textContent = s.peak_urad.toPrecision(4);
    tr.insertCell().textContent = s.peak_urad_per_nm.toPrecision(4);
    tr.insertCell().textContent = s.coupled_peak_urad.toPrecision(3) + " (" + s.coupled_axis + ")";
    tr.insertCell().textContent = r.coupling.filter((c) => c.from === s.axis)
      .map((c) => "→ " + c.to + " " + c.peak_db.toFixed(1) + " dB at " + c.peak_hz.toPrecision(3) + " Hz").join("; ");
  }
  await Plotly.react("disturbance", r.figure.data, r.figure.layout, { displaylogo: false, responsive: true });
  status.className = "status";
  status.textContent = "in " + (r.seconds * 1000).toFixed(0) + " ms" +
    (r.diverged.length ? "; diverged: the step on " + r.diverged.join(", ") : "");
  studio.distDone = seq;
}

function cursorShapes() {
  return studio.cursors.flatMap((x, k) => x === null ? [] : [{
    type: "line", xref: "x", yref: "paper", x0: x, x1: x, y0: 0, y1: 1,
    line: { color: "#000", width: 1.2, dash: k ? "dashdot" : "solid" },
  }]);
}

async function drawCursors() {
  const div = document.getElementById("move"), out = document.getElementById("cursor-readout");
  if (!div.data) return;
  await Plotly.relayout(div, { shapes: [...studio.moveShapes, ...cursorShapes()] });
  const [t1, t2] = studio.cursors;
  if (t1 === null || t2 === null) { out.replaceChildren(); return; }
  let r;
  try {
    r = await api("/api/cursors", { signal: document.getElementById("cur-signal").value, t1, t2 });
  } catch (e) {
    out.replaceChildren();
    out.createTHead().insertRow().innerHTML = "<th class=err></th>";
    out.rows[0].cells[0].textContent = e.message;
    studio.cursorReads += 1;
    return;
  }
  out.replaceChildren();
  out.createTHead().insertRow().innerHTML = "<th>Δt = " + (r.dt * 1000).toFixed(3) + " ms</th><th>y(t₁)</th><th>y(t₂)</th><th>Δy</th>";
  for (const a of r.axes) {
    const tr = out.insertRow();
    tr.insertCell().outerHTML = "<th>" + a.name + " [" + r.unit + "]</th>";
    for (const k of ["y1", "y2", "dy"]) {
      const td = tr.insertCell(); td.dataset.axis = a.name; td.dataset.col = k; td.dataset.value = String(a[k]);
      td.textContent = Number(a[k]).toPrecision(5);
    }
  }
  out.dataset.dt = String(r.dt);
  studio.cursorReads += 1;
}

function setCursors() {
  const v = (id) => { const s = document.getElementById(id).value.trim(); return s === "" ? null : Number(s); };
  studio.cursors = [v("cur1"), v("cur2")];
  drawCursors();
}

function triggerOf() {
  const num = (id) => document.getElementById(id).value;
  return {
    signal: document.getElementById("trig-signal").value, axis: document.getElementById("trig-axis").value,
    threshold: num("trig-thr"), pre_s: Number(num("trig-pre")) / 1000, post_s: Number(num("trig-post")) / 1000,
  };
}

async function workspace() {
  const seq = ++studio.workspaceSeq;
  const status = document.getElementById("workspace-status");
  status.className = "status busy"; status.textContent = "computing…";
  let r;
  try {
    r = await api("/api/workspace", {});
  } catch (e) {
    status.className = "status"; status.textContent = "error: " + e.message;
    return;
  }
  if (seq !== studio.workspaceSeq) return;
  const div = document.getElementById("workspace");
  await Plotly.react(div, r.figure.data, r.figure.layout, { displaylogo: false, responsive: true });
  if (!div.dataset.clicks) {
    div.dataset.clicks = "1";
    div.on("plotly_click", (ev) => {
      const p = ev.points[0];
      document.getElementById("f-pose-elbow_deg").value = p.y;
      document.getElementById("f-pose-wrist_deg").value = p.x;
      analyze("pose.elbow_deg");
    });
  }
  studio.workspaceCells = r.cells;
  const bad = r.cells.filter((c) => !c.stable).length;
  status.className = "status";
  status.textContent = r.cells.length + " plants" + (bad ? ", " + bad + " unstable" : "") + " in " + (r.seconds * 1000).toFixed(0) + " ms";
  studio.workspaceDone = seq;
}

async function move() {
  const seq = ++studio.moveSeq;
  const status = document.getElementById("move-status");
  status.className = "status busy"; status.textContent = "simulating…";
  let r;
  try {
    r = await api("/api/move", {
      signals: studio.signals || null, tolerance_um: document.getElementById("wafer-tol").value,
      envelope: studio.envelope, trigger: studio.trigger,
    });
  } catch (e) {
    status.className = "status"; status.textContent = "error: " + e.message;
    if (e.message.startsWith("tolerance_um")) document.getElementById("wafer-tol").classList.add("bad");
    if (/^(threshold|pre_s|post_s|signal|axis)/.test(e.message)) {
      document.getElementById("trig-status").textContent = e.message; studio.trigger = null;
    }
    studio.moveDone = seq;
    return;
  }
  if (seq !== studio.moveSeq) return;
  document.getElementById("wafer-tol").classList.remove("bad");
  const t = document.getElementById("move-table");
  t.replaceChildren();
  const cols = r.pinned ? ["max_error", "a_max_error", "rms_error", "final_error"] : ["max_error", "rms_error", "final_error"];
  t.createTHead().insertRow().innerHTML = "<th>axis</th>" + (r.pinned ? "<th>max |e| (B)</th><th>max |e| (A)</th>" : "<th>max |e|</th>") +
    "<th>rms e</th><th>final e</th>";
  for (const a of r.axes) {
    const tr = t.insertRow();
    tr.insertCell().outerHTML = "<th>" + a.name + "</th>";
    for (const k of cols) {
      const td = tr.insertCell();
      td.dataset.axis = a.name; td.dataset.col = k; td.dataset.value = String(a[k]);
      td.textContent = Number(a[k]).toPrecision(4) + " " + a.unit;
    }
  }
  showSignals(r.signals, r.shown);
  studio.units = r.units;
  document.getElementById("trig-unit").textContent = r.units[document.getElementById("trig-signal").value] || "";
  const w = r.wafer;
  await Plotly.react("wafer", w.figure.data, w.figure.layout, { displaylogo: false, responsive: true });
  const ws = document.getElementById("wafer-status");
  ws.dataset.worst = String(w.worst_um);
  ws.textContent = "worst " + w.worst_um.toFixed(1) + " µm at " + w.worst_t.toFixed(3) + " s; " +
    (w.inside_from_s === null ? "still outside the band at the end" :
      "inside ±" + w.tolerance_um + " µm from " + w.inside_from_s.toFixed(3) + " s (the reference stops at " + w.reference_end_s.toFixed(3) + " s)");
  await Plotly.react("move", r.figure.data, r.figure.layout, { displaylogo: false, responsive: true });
  studio.moveShapes = r.figure.layout.shapes || [];
  const scope = document.getElementById("move");
  if (!scope.dataset.clicks) {
    scope.dataset.clicks = "1";
    scope.on("plotly_click", (ev) => {
      const id = studio.clickNext ? "cur2" : "cur1";
      document.getElementById(id).value = Number(ev.points[0].x).toFixed(4);
      studio.clickNext ^= 1;
      setCursors();
    });
  }
  document.getElementById("events").textContent = r.events.length
    ? "events: " + r.events.map((e) => e.kind + " (" + e.axis + ") at " + e.time.toFixed(4) + " s").join("; ")
    : "no events in the run";
  const es = document.getElementById("envelope-status");
  es.textContent = r.envelope ? r.envelope.draws + " runs (payload " + Math.min(...r.envelope.payloads_kg).toFixed(2) + "–" +
    Math.max(...r.envelope.payloads_kg).toFixed(2) + " kg), " + r.envelope.diverged + " diverged, " +
    (r.envelope.seconds * 1000).toFixed(0) + " ms" : (r.envelope_error || "");
  const ts = document.getElementById("trig-status");
  if (r.trigger) {
    const w = r.trigger;
    ts.dataset.crossing = w.crossing_s === null ? "" : String(w.crossing_s);
    ts.textContent = w.crossing_s === null ? "no crossing of " + w.threshold + " " + w.unit + ": free run"
      : "crossed at " + w.crossing_s.toFixed(4) + " s; window " + w.start_s.toFixed(4) + "–" + w.end_s.toFixed(4) + " s";
  } else if (!ts.textContent.match(/^(threshold|pre_s|post_s)/)) { ts.textContent = ""; ts.dataset.crossing = ""; }
  await drawCursors();
  status.className = "status";
  status.textContent = r.diverged ? "diverged: " + r.diverged : "simulated in " + (r.seconds * 1000).toFixed(0) + " ms";
  studio.moves += 1;
  studio.moveDone = seq;
  document.body.dataset.moves = String(studio.moves);
}

function showSignals(all, shown) {
  const box = document.getElementById("signals");
  if (box.childElementCount) return;
  all.forEach((name, k) => {
    const label = document.createElement("label"), cb = document.createElement("input");
    cb.type = "checkbox"; cb.id = "signal-" + k; cb.value = name; cb.checked = shown.includes(name);
    cb.addEventListener("change", () => {
      studio.signals = [...box.querySelectorAll("input:checked")].map((e) => e.value);
      move();
    });
    label.append(cb, " " + name);
    box.append(label);
    for (const id of ["trig-signal", "cur-signal"]) {
      const o = document.createElement("option"); o.value = name; o.textContent = name;
      document.getElementById(id).append(o);
    }
  });
}

async function pin(on) {
  await api(on ? "/api/pin" : "/api/unpin", {});
  document.getElementById("unpin").disabled = !on;
  await move();
}

function tuneText(r) {
  const t = r.seconds.toFixed(1) + " s";
  if (r.running) {
    if (r.stage === "plant sides") return "tuning: plant sides " + r.done + "/" + r.total + " built, " + t;
    if (r.stage === "search") return "tuning: " + r.done + " candidates evaluated, " + t;
    return "tuning: " + r.stage + ", " + t;
  }
  if (r.error) return "tuner failed: " + r.error;
  const done = "tuned in " + t + ": " + r.evaluations + " candidates on " + r.plants + " plants";
  const c = r.certificate;
  if (!c) return done + " (not certified: tick 'certify', or scaralab tune)";
  return done + "; certificate " + (c.passed ? "PASSED" : "FAILED") + " (the exact loop analysis at " +
    c.plants_checked + " plants and " + c.between_grid_points + " poses between them, " + c.seconds.toFixed(1) + " s)" +
    (c.unstable.length ? "; unstable at " + c.unstable.join(", ") : "") + (c.failures.length ? "; " + c.failures.join("; ") : "");
}

function showTuned(r) {
  const t = document.getElementById("tune-table");
  t.replaceChildren();
  t.createTHead().insertRow().innerHTML = "<th>axis</th><th>GM before → after [dB]</th><th>PM before → after [deg]</th>" +
    "<th>M_s before → after</th><th>worst over the set: GM / PM / M_s</th><th>binding</th>";
  const cert = r.certificate;
  if (cert) t.tHead.rows[0].insertCell(5).outerHTML = "<th>certified: GM / PM / M_s</th>";
  r.after.axes.forEach((a, j) => {
    const b = r.before.axes[j], w = r.worst[j], bind = r.binding[j], tr = t.insertRow();
    tr.insertCell().outerHTML = "<th>" + a.name + "</th>";
    tr.insertCell().textContent = fmt(b.gain_margin_db, "") + " → " + fmt(a.gain_margin_db, "");
    tr.insertCell().textContent = fmt(b.phase_margin_deg, "") + " → " + fmt(a.phase_margin_deg, "");
    tr.insertCell().textContent = fmt(b.peak_sensitivity, "peak_sensitivity") + " → " + fmt(a.peak_sensitivity, "peak_sensitivity");
    tr.insertCell().textContent = fmt(w.gain_margin_db, "") + " / " + fmt(w.phase_margin_deg, "") + " / " + fmt(w.peak_sensitivity, "peak_sensitivity");
    if (cert) {
      const x = cert.axes.find((e) => e.axis === a.name), td = tr.insertCell();
      td.dataset.certified = "1";
      td.textContent = x ? fmt(x.gain_margin_db, "") + " / " + fmt(x.phase_margin_deg, "") + " / " + fmt(x.peak_sensitivity, "peak_sensitivity") : "—";
    }
    const c = tr.insertCell(); c.className = "hint"; c.textContent = bind.constraint + " at " + bind.plant;
  });
}

async function tune() {
  const status = document.getElementById("tune-status");
  document.getElementById("tune").disabled = true;
  let r = await api("/api/tune", { certify: document.getElementById("tune-certify").checked });
  status.className = "status busy";
  studio.tuneLog = [];
  while (r.running) {
    status.textContent = tuneText(r);
    studio.tuneLog.push(status.textContent);
    await new Promise((done) => setTimeout(done, 250));
    r = await api("/api/tune/status", {});
  }
  status.className = "status";
  status.textContent = tuneText(r);
  document.getElementById("tune").disabled = false;
  if (!r.error) { showTuned(r); document.getElementById("tune-apply").disabled = false; }
  studio.tuned = (studio.tuned || 0) + 1;
}

async function tuneApply() {
  buildForm(await api("/api/tune/apply", {}));
  document.getElementById("tune-apply").disabled = true;
  await analyze(null);
}

async function fileRequest(path, kind) {
  const status = document.getElementById("file-status");
  try {
    const r = await api("/api/" + kind, { path });
    if (kind === "load") { buildForm(r); status.textContent = "loaded " + (r.source || path); await analyze(null); }
    else status.textContent = "saved " + r.path;
  } catch (e) {
    status.textContent = kind + " failed: " + e.message;
  }
}

document.getElementById("workspace-show").addEventListener("click", () => {
  studio.workspaceOn = true;
  document.getElementById("workspace").hidden = false;
  workspace();
});
document.getElementById("wafer-tol").addEventListener("change", () => move());
document.getElementById("dist-show").addEventListener("click", () => {
  studio.distOn = true;
  document.getElementById("disturbance").hidden = false;
  disturbance();
});
document.getElementById("envelope").addEventListener("change", (ev) => { studio.envelope = ev.target.checked; move(); });
document.getElementById("trig-on").addEventListener("click", () => {
  document.getElementById("trig-status").textContent = ""; studio.trigger = triggerOf(); move();
});
document.getElementById("trig-off").addEventListener("click", () => {
  document.getElementById("trig-status").textContent = ""; studio.trigger = null; move();
});
for (const id of ["cur1", "cur2"]) document.getElementById(id).addEventListener("change", () => setCursors());
document.getElementById("cur-signal").addEventListener("change", () => drawCursors());
document.getElementById("trig-signal").addEventListener("change", (ev) => {
  document.getElementById("trig-unit").textContent = (studio.units || {})[ev.target.value] || "";
});
document.getElementById("tune").addEventListener("click", () => tune());
document.getElementById("tune-apply").addEventListener("click", () => tuneApply());
document.getElementById("pin").addEventListener("click", () => pin(true));
document.getElementById("unpin").addEventListener("click", () => pin(false));
document.getElementById("save").addEventListener("click", () => fileRequest(document.getElementById("save-path").value, "save"));
document.getElementById("load").addEventListener("click", () => fileRequest(document.getElementById("load-path").value, "load"));

(async () => {
  buildForm(await api("/api/state"));
  await analyze(null);
})();
