"""The standalone check beside the exported code: test vectors of a run, a C harness and a Makefile, so that
``make test`` compiles the controller and compares it with the vectors on the target's toolchain, without Python.

The vectors are a run of the scenario (its first ``vector_duration`` seconds) with the law's compiled step as the
controller (:class:`Recorder`): per servo sample the step's inputs (encoder positions, measured velocities, the
reference) and outputs (current command, model torque), and per current-loop tick the current loop's inputs (the
active command, the measured current) and output (the voltage). The harness starts from the run's initial state,
feeds the C functions the recorded inputs and checks every output against the recorded one within the precision's
tolerance of that signal's peak on that axis (:data:`TOLERANCE`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..sim.outside import EnginePlant, LawController, ServoOutput, simulate_with_plant
from ..sim.simulate import PreparedRun
from .constants import Precision, comment
from .emit import CSources
from .names import fields

__all__ = ["TOLERANCE", "Recorder", "record_vectors", "vectors_text", "harness_source", "makefile"]

#: the harness' tolerance per precision, relative to each signal's peak on each axis (the back-to-back tests'
#: bounds: tests/test_codegen.py)
TOLERANCE = {Precision.DOUBLE: 1e-12, Precision.FLOAT32: 1e-4}


class Recorder:
    """A controller (default the law's own, :class:`~scaralab.sim.outside.LawController`; the fixed-point export's
    :class:`~scaralab.codegen.fixed.FixedCascade` or :class:`~scaralab.codegen.fixed_ct.FixedComputedTorque`)
    recording its inputs and outputs (see the module)."""

    def __init__(self, inner=None):
        self.inner = LawController() if inner is None else inner

    def reset(self, run: PreparedRun) -> None:
        self.initial = run.state.copy()
        self.ref = (run.ref_q, run.ref_qd, run.ref_qdd)
        self.inner.reset(run)
        self.servo_rows: list[np.ndarray] = []
        self.current_rows: list[np.ndarray] = []

    def servo(self, n: int, q_meas: np.ndarray, qd_meas: np.ndarray) -> ServoOutput:
        out = self.inner.servo(n, q_meas, qd_meas)
        rq, rqd, rqdd = self.ref
        self.servo_rows.append(np.concatenate([q_meas, qd_meas, rq[n], rqd[n], rqdd[n], out.current,
                                               out.model_torque]))  # fmt: skip
        return out

    def current(self, i_cmd: np.ndarray, i_meas: np.ndarray) -> np.ndarray:
        v = self.inner.current(i_cmd, i_meas)
        self.current_rows.append(np.concatenate([i_cmd, i_meas, v]))
        return v


@dataclasses.dataclass(frozen=True)
class Vectors:
    """A recorded run: ``initial`` (4, n_state), ``servo`` (n, 28): q_meas, qd_meas, q_ref, qd_ref, qdd_ref,
    i_cmd, tau_ff; ``current`` (n · k, 12): i_cmd, i_meas, v, with k = ``current_per_servo`` (0 with an ideal
    current loop)."""

    initial: np.ndarray
    servo: np.ndarray
    current: np.ndarray
    current_per_servo: int

    def peaks(self) -> np.ndarray:
        """(3, 4) peak per axis of the current command, the model torque and the voltage."""
        i = np.max(np.abs(self.servo[:, 20:24]), axis=0)
        t = np.max(np.abs(self.servo[:, 24:28]), axis=0)
        v = np.max(np.abs(self.current[:, 8:12]), axis=0) if self.current.size else np.zeros(4)
        return np.vstack([i, t, v])


def record_vectors(scenario, vector_duration: float, controller=None) -> Vectors:
    """The first ``vector_duration`` seconds of ``scenario`` with its law's compiled step (or ``controller``: the
    fixed-point emulation) as the controller, on scaralab's plant (no C compiler needed); without the drive safety
    functions, which the export does not hold."""
    short = dataclasses.replace(scenario, duration=min(float(vector_duration), scenario.run_duration()), safety=None)
    rec = Recorder(controller)
    simulate_with_plant(short, EnginePlant(short), controller=rec)
    servo = np.array(rec.servo_rows)
    current = np.array(rec.current_rows) if rec.current_rows else np.zeros((0, 12))
    per = current.shape[0] // servo.shape[0]
    return Vectors(rec.initial, servo, current, per)


def vectors_text(vectors: Vectors, sources: CSources) -> str:
    """The vectors file the harness reads: a comment header, then numbers separated by white space (17
    significant digits: each double reads back exactly)."""
    tol = TOLERANCE[sources.precision]
    lines = [
        f"# test vectors of {sources.header_name}: scenario sha256 {sources.digest}, law {sources.law.name}",
        "# n_servo current_per_servo n_state tolerance; peaks (current command, model torque, voltage) x 4 axes;",
        "# the initial state (4 x n_state, the layout's order); per servo sample q_meas qd_meas q_ref qd_ref qdd_ref",
        "# i_cmd tau_ff (x 4), then current_per_servo lines i_cmd i_meas v (x 4)",
        f"{vectors.servo.shape[0]} {vectors.current_per_servo} {vectors.initial.shape[1]} {tol!r}",
        " ".join(f"{v:.17g}" for v in vectors.peaks().ravel()),
        " ".join(f"{v:.17g}" for v in vectors.initial.ravel()),
    ]
    k = vectors.current_per_servo
    for n, row in enumerate(vectors.servo):
        lines.append(" ".join(f"{v:.17g}" for v in row))
        for c in vectors.current[n * k : (n + 1) * k]:
            lines.append(" ".join(f"{v:.17g}" for v in c))
    return "\n".join(lines) + "\n"


def _load_state(sources: CSources) -> str:
    p = sources.prefix
    if sources.fixed is not None:  # each field rounded to its Q format by the export's own function
        return (
            f"static void load_state({p}_state *s, const double *v, int n_state)\n{{\n    {p}_load(s, v, n_state);\n}}"
        )
    body = []
    for f in fields(sources.law.layout.state):
        for k, slot in enumerate(f.slots):
            target = f"s->axis[j].{f.name}[{k}]" if f.array else f"s->axis[j].{f.name}"
            body.append(f"        {target} = ({_ctype(sources, f.kind)})v[j * n_state + {slot}];")
    lines = [f"static void load_state({p}_state *s, const double *v, int n_state)", "{", "    int j;",
             "    for (j = 0; j < 4; ++j) {", *body, "    }", "}"]  # fmt: skip
    return "\n".join(lines)


def _ctype(sources: CSources, kind: str) -> str:
    return f"{sources.prefix}_{kind}"


def harness_source(sources: CSources) -> str:
    """The C harness (C99, stdio): reads the vectors, runs the controller on their inputs, compares."""
    p = sources.prefix
    law = comment(sources.law.name)
    return f"""/* Test harness of {sources.header_name} (generated by scaralab with it): feeds the controller the
 * recorded inputs of vectors.txt and compares each output with the recorded one within the tolerance of that
 * signal's peak on that axis. Exit status 0: every output within it. Scenario sha256 {sources.digest}, law {law}. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "{sources.header_name}"

static FILE *in;

static double next(void)
{{
    double x;
    int c;
    while ((c = fgetc(in)) == '#') {{ /* a comment line */
        while ((c = fgetc(in)) != '\\n' && c != EOF) {{
        }}
    }}
    if (c != EOF) {{
        ungetc(c, in);
    }}
    if (fscanf(in, "%lf", &x) != 1) {{
        fprintf(stderr, "harness: vectors file ends early or holds a non-number\\n");
        exit(2);
    }}
    return x;
}}

{_load_state(sources)}

static const char *const SIGNAL[3] = {{"current command", "model torque", "voltage"}};
static const char *const AXIS[4] = {{"shoulder", "elbow", "wrist", "z"}};
static double worst[3][4];
static long failures;

static void check(int signal, int axis, double got, double want, double peak, double tol, long sample)
{{
    const double d = fabs(got - want);
    const double rel = peak > 0.0 ? d / peak : (d > 0.0 ? HUGE_VAL : 0.0);
    if (rel > worst[signal][axis]) {{
        worst[signal][axis] = rel;
    }}
    if (d > tol * peak) {{
        if (failures < 10) {{
            fprintf(stderr, "sample %ld: %s %s = %.17g, expected %.17g (|diff| %.3g > %.3g x peak %.6g)\\n", sample,
                    AXIS[axis], SIGNAL[signal], got, want, d, tol, peak);
        }}
        ++failures;
    }}
}}

int main(int argc, char **argv)
{{
    {p}_state s;
    {p}_pos q_meas[4], q_ref[4];
    {p}_real qd_meas[4], qd_ref[4], qdd_ref[4], i_out[4], i_cmd[4], i_meas[4], v[4];
    double peak[3][4], want[8], *state0;
    long n, n_servo;
    int per, n_state, k, j, sig;
    double tol;
    in = fopen(argc > 1 ? argv[1] : "vectors.txt", "r");
    if (!in) {{
        perror(argc > 1 ? argv[1] : "vectors.txt");
        return 2;
    }}
    n_servo = (long)next();
    per = (int)next();
    n_state = (int)next();
    tol = next();
    for (sig = 0; sig < 3; ++sig) {{
        for (j = 0; j < 4; ++j) {{
            peak[sig][j] = next();
        }}
    }}
    state0 = malloc(sizeof(double) * 4 * (size_t)n_state);
    if (!state0) {{
        return 2;
    }}
    for (k = 0; k < 4 * n_state; ++k) {{
        state0[k] = next();
    }}
    {p}_init(&s);
    load_state(&s, state0, n_state);
    free(state0);
    for (n = 0; n < n_servo; ++n) {{
        for (j = 0; j < 4; ++j) q_meas[j] = next();
        for (j = 0; j < 4; ++j) qd_meas[j] = ({p}_real)next();
        for (j = 0; j < 4; ++j) q_ref[j] = next();
        for (j = 0; j < 4; ++j) qd_ref[j] = ({p}_real)next();
        for (j = 0; j < 4; ++j) qdd_ref[j] = ({p}_real)next();
        for (j = 0; j < 8; ++j) want[j] = next();
        {p}_step(&s, q_meas, qd_meas, q_ref, qd_ref, qdd_ref, i_out);
        for (j = 0; j < 4; ++j) {{
            check(0, j, (double)i_out[j], want[j], peak[0][j], tol, n);
            check(1, j, (double)s.axis[j].tauff, want[4 + j], peak[1][j], tol, n);
        }}
        for (k = 0; k < per; ++k) {{
            for (j = 0; j < 4; ++j) i_cmd[j] = ({p}_real)next();
            for (j = 0; j < 4; ++j) i_meas[j] = ({p}_real)next();
            for (j = 0; j < 4; ++j) want[j] = next();
            {p}_current_step(&s, i_cmd, i_meas, v);
            for (j = 0; j < 4; ++j) {{
                check(2, j, (double)v[j], want[j], peak[2][j], tol, n);
            }}
        }}
    }}
    fclose(in);
    for (sig = 0; sig < 3; ++sig) {{
        printf("%-16s max |diff|/peak per axis:", SIGNAL[sig]);
        for (j = 0; j < 4; ++j) {{
            printf(" %.3g", worst[sig][j]);
        }}
        printf("\\n");
    }}
    if (failures) {{
        printf("FAIL: %ld outputs beyond %.3g of their peak (%ld servo samples)\\n", failures, tol, n_servo);
        return 1;
    }}
    printf("PASS: %ld servo samples, every output within %.3g of its peak\\n", n_servo, tol);
    return 0;
}}
"""


def makefile(sources: CSources) -> str:
    """The Makefile: ``make test`` compiles the controller and the harness with the export's flags and runs the
    check; ``make lib`` the controller alone as an object file."""
    h, c = sources.header_name, sources.source_name
    return f"""# Generated by scaralab with {h}.
# `make test` compiles the controller and its harness and checks the test vectors.
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -pedantic -O2
LDLIBS ?= -lm

test: harness
\t./harness vectors.txt

harness: harness.c {c} {h}
\t$(CC) $(CFLAGS) -o harness harness.c {c} $(LDLIBS)

lib: {sources.prefix}.o

{sources.prefix}.o: {c} {h}
\t$(CC) $(CFLAGS) -c -o $@ {c}

clean:
\trm -f harness {sources.prefix}.o

.PHONY: test lib clean
"""
