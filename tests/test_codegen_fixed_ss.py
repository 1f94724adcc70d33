"""The fixed-point state-space block (scaralab.codegen.fixed_ss, codegen/fixed_statespace.c): computed torque's
H∞ outer loop in 32-bit fixed point.

- the chunked row sum against exact integer arithmetic (Python's unbounded ints, each term rounded half up from
  the exact rational), seeded, where no clipping happens, and its clipping where it does;
- the C (compiled with -std=c99 -Wall -Wextra -Werror -pedantic, and UBSan where the compiler has it: a signed
  int64 overflow aborts the run) equal to the Python emulation bit for bit: on the paper robot's three H∞ blocks
  (order 10) driven by a tracking-error-like input, and on random blocks of every order up to OUTER_MAX_ORDER with
  extreme coefficients, states and shifts (saturations and overflow counts included);
- the quantised block against the design in double: the output within 1e-6 of its peak on the H∞ blocks;
- the pole check: the three H∞ blocks pass (their quantised poles inside the unit circle, within a tenth of the
  design's distance to it), a pole that the rounding puts on the unit circle and a bound the H∞ block misses are
  refused naming the law, the axis and the block; an order beyond OUTER_MAX_ORDER is refused;
- computed torque with the three H∞ outer loops on 0.08 s of the paper's shoulder move: the double emulator is the
  compiled step, the advisor's formats, no overflow, the exported C the emulation bit for bit (make test, SIL),
  within the advisor's bound, the tracking cost under a tenth of an encoder count.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from fractions import Fraction

import numpy as np
import pytest

import scaralab
from scaralab.codegen import ExportError, advise_formats, check_formats, export_c, run_sil
from scaralab.codegen.advisor import propose_format
from scaralab.codegen.build import C_FLAGS
from scaralab.codegen.fixed import BIG, Pair, fixed_law, to_fixed
from scaralab.codegen.fixed_ss import CHUNK, FixedBlock, block_peaks, dot
from scaralab.control import ServoConfig
from scaralab.control.laws.computed_torque import OUTER_MAX_ORDER
from scaralab.control.servo import OuterLoops
from scaralab.model.records import replace
from scaralab.sim.outside import EnginePlant, LawController, simulate_with_plant

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc): the C block's checks need it")

FIXED_OPS_C = "src/scaralab/codegen/fixed_ops.c"
BLOCK_C = "src/scaralab/codegen/fixed_statespace.c"
#: the closed-loop test's share of the paper's shoulder move [s]
SHORT = 0.08

DRIVER = r"""
#include <inttypes.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#define SL_FX_ANTI_WINDUP 1
#include "fixed_ops.c"
#include "fixed_statespace.c"

/* per block: n ticks, [C D] coefficients and shifts, [A B] ones, x0, then per tick e ed; per tick prints v and x */
int main(void)
{
    int n, ticks, i, t, blocks, b;
    if (scanf("%d", &blocks) != 1) {
        return 2;
    }
    for (b = 0; b < blocks; ++b) {
        int32_t kc[SL_FX_SS_MAX + 2], ka[SL_FX_SS_MAX * (SL_FX_SS_MAX + 2)], x[SL_FX_SS_MAX];
        int sc[SL_FX_SS_MAX + 2], sa[SL_FX_SS_MAX * (SL_FX_SS_MAX + 2)];
        int32_t over_v = 0, over_x[SL_FX_SS_MAX] = {0};
        if (scanf("%d %d", &n, &ticks) != 2 || n < 1 || n > SL_FX_SS_MAX) {
            return 2;
        }
        for (i = 0; i < n + 2; ++i) {
            if (scanf("%" SCNd32 " %d", &kc[i], &sc[i]) != 2) {
                return 2;
            }
        }
        for (i = 0; i < n * (n + 2); ++i) {
            if (scanf("%" SCNd32 " %d", &ka[i], &sa[i]) != 2) {
                return 2;
            }
        }
        for (i = 0; i < n; ++i) {
            if (scanf("%" SCNd32, &x[i]) != 1) {
                return 2;
            }
        }
        for (t = 0; t < ticks; ++t) {
            int32_t e, ed, v;
            if (scanf("%" SCNd32 " %" SCNd32, &e, &ed) != 2) {
                return 2;
            }
            v = sl_fx_ss_output(x, n, e, ed, kc, sc, &over_v);
            sl_fx_ss_advance(x, n, e, ed, ka, sa, over_x);
            printf("%" PRId32, v);
            for (i = 0; i < n; ++i) {
                printf(" %" PRId32, x[i]);
            }
            printf("\n");
        }
        printf("%" PRId32, over_v);
        for (i = 0; i < n; ++i) {
            printf(" %" PRId32, over_x[i]);
        }
        printf("\n");
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    """The block's C and the driver, compiled under the export's flags (with UBSan where the compiler links it)."""
    folder = tmp_path_factory.mktemp("ss")
    for f in (FIXED_OPS_C, BLOCK_C):
        shutil.copy(f, folder)
    (folder / "driver.c").write_text(DRIVER)
    exe = folder / "driver"
    base = ["cc", *C_FLAGS, "-I", str(folder), str(folder / "driver.c"), "-o", str(exe), "-lm"]
    ubsan = ["-fsanitize=undefined", "-fno-sanitize-recover=undefined"]
    if subprocess.run(base[:1] + ubsan + base[1:], capture_output=True).returncode != 0:
        subprocess.run(base, check=True, capture_output=True, text=True)
    return exe


def _run_c(exe, cases):
    """cases: (block, x0, e, ed) with int inputs; per case the outputs (ticks, 1 + n) and the overflow counts."""
    lines = [str(len(cases))]
    for blk, x0, e, ed in cases:
        n = blk.order
        lines.append(f"{n} {len(e)}")
        lines += [f"{k} {s}" for k, s in zip(blk.kc.tolist(), blk.sc.tolist())]
        lines += [f"{k} {s}" for k, s in zip(blk.ka.ravel().tolist(), blk.sa.ravel().tolist())]
        lines.append(" ".join(map(str, x0)))
        lines += [f"{a} {b}" for a, b in zip(e, ed)]
    res = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    rows = [list(map(int, ln.split())) for ln in res.stdout.strip().split("\n")]
    out, i = [], 0
    for _, _, e, _ in cases:
        out.append((np.array(rows[i : i + len(e)]), np.array(rows[i + len(e)])))
        i += len(e) + 1
    return out


def _run_py(blk, x0, e, ed):
    x, rows, over_v, over_x = list(x0), [], 0, np.zeros(blk.order, np.int64)
    for ek, edk in zip(e, ed):
        v, ov = blk.output(x, ek, edk)
        x, ox = blk.advance(x, ek, edk)
        over_v += ov
        over_x += np.array(ox)
        rows.append([v, *x])
    return np.array(rows), np.array([over_v, *over_x.tolist()])


@pytest.fixture(scope="module")
def hinf_loops():
    """The paper robot's H∞ outer loops (20 Hz, Tustin at the servo period: order 10), per rotary axis."""
    from scaralab.synthesis import design_hinf, outer_loop

    robot, dt = scaralab.paper_robot(), ServoConfig().servo_period
    return {axis: outer_loop(design_hinf(robot, axis, bandwidth_hz=20.0, analyse=False).controller, dt, label="hinf")
            for axis in ("shoulder", "elbow", "wrist")}  # fmt: skip


@pytest.fixture(scope="module")
def hinf_blocks(hinf_loops):
    """The H∞ outer loops' (A, B, C, D) per rotary axis."""
    return {axis: loop.matrices() for axis, loop in hinf_loops.items()}


def _error_input(seed: int, ticks: int = 800, dt: float = 2.5e-4):
    """A tracking-error-like input: tens of µrad at a few hertz plus µrad noise (seeded), and ė = its difference."""
    rng = np.random.default_rng(seed)
    t = np.arange(ticks) * dt
    e = 3e-5 * np.sin(2 * np.pi * 3.0 * t) * np.exp(-t) + 1e-6 * rng.standard_normal(ticks)
    return e, np.gradient(e, dt)


def _hinf_fixed(abcd, e, ed, margin=2.0):
    a, b, c, d = abcd
    peak, v = block_peaks(a, b, c, d, e, ed)
    n_in = [propose_format(np.abs(e).max(), margin), propose_format(np.abs(ed).max(), margin)]
    nv = propose_format(np.abs(v).max(), margin)
    blk = FixedBlock.quantise(a, b, c, d, nx=[propose_format(p, margin) for p in peak], n_in=n_in, nv=nv,
                              where="computed_torque outer loop of the shoulder (hinf)")  # fmt: skip
    return blk, v


def _exact_term(z: int, k: int, s: int) -> int:
    """z k 2^-s rounded half up, from the exact rational (no shift tricks)."""
    return int((Fraction(z * k, 1) / Fraction(2) ** s + Fraction(1, 2)).__floor__())


def test_chunked_sum_is_the_exact_sum_of_rounded_terms_and_clips_only_beyond_2_60():
    rng = np.random.default_rng(7)
    for _ in range(400):
        n = int(rng.integers(1, OUTER_MAX_ORDER + 3))
        z = rng.integers(-(2**31), 2**31, n).tolist()
        k = rng.integers(-(2**31), 2**31, n).tolist()
        s = rng.integers(1, 62, n).tolist()
        exact = [_exact_term(a, b, c) for a, b, c in zip(z, k, s)]
        if max(abs(sum(exact[:i])) for i in range(1, n + 1)) < BIG:  # no clip anywhere: the exact sum
            assert dot(z, k, s) == sum(exact)
    # 14 terms of +2^60 (left-shifted products clipped to 2^60): the first chunk holds 7, clipped to 2^60, then 6 more,
    # clipped, then 1: at most 7 x 2^60 in the int64 at any point
    z, k, s = [2**31 - 1] * 14, [2**31 - 1] * 14, [-10] * 14
    assert dot(z, k, s) == BIG + BIG
    assert dot(z[:CHUNK], k[:CHUNK], s[:CHUNK]) == CHUNK * BIG
    # a positive first chunk clipped to 2^60, one more 2^60, then six -2^58 bring the sum back (the exact sum would be
    # 8 x 2^60 - 6 x 2^58): the saturating arithmetic's answer
    assert dot([1] * 8 + [-1] * 6, [1] * 14, [-60] * 8 + [-58] * 6) == 2 * BIG - 6 * 2**58


@needs_cc
def test_c_block_is_the_emulation_bit_for_bit_on_the_hinf_blocks(driver, hinf_blocks):
    cases, expected = [], []
    for j, abcd in enumerate(hinf_blocks.values()):
        e, ed = _error_input(seed=j)
        blk, v = _hinf_fixed(abcd, e, ed)
        ei, edi = to_fixed(e, blk.n_in[0]).tolist(), to_fixed(ed, blk.n_in[1]).tolist()
        cases.append((blk, [0] * blk.order, ei, edi))
        # the quantised block against the design in double: within 1e-6 of the output's peak, no overflow
        rows, over = _run_py(blk, [0] * blk.order, ei, edi)
        vq = np.ldexp(rows[:, 0].astype(float), -blk.nv)
        assert np.abs(vq - v).max() < 1e-6 * np.abs(v).max()
        assert not over.any()
        expected.append((rows, over))
    for (py_rows, py_over), (rows, over) in zip(expected, _run_c(driver, cases)):
        np.testing.assert_array_equal(rows, py_rows)
        np.testing.assert_array_equal(over, py_over)


@needs_cc
def test_c_block_is_the_emulation_bit_for_bit_at_the_extremes(driver):
    """Random blocks of every order with int32 extremes, coefficients in any format and shifts of either sign
    (left-shifted products clip at 2^60, rows of up to 14 terms): saturations and overflow counts equal."""
    rng = np.random.default_rng(11)
    cases = []
    for n in range(1, OUTER_MAX_ORDER + 1):
        scale = 10.0 ** rng.uniform(-6, 6, (n, n + 2))
        a = rng.standard_normal((n, n)) * scale[:, :n]
        b = rng.standard_normal((n, 2)) * scale[:, n:]
        c, d = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6, n), rng.standard_normal(2) * 1e3
        blk = FixedBlock.quantise(a, b, c, d, nx=rng.integers(-5, 61, n), n_in=rng.integers(0, 61, 2),
                                  nv=int(rng.integers(0, 61)), where="random block")  # fmt: skip
        ext = np.array([-(2**31), 2**31 - 1, 0, -1, 1])
        ticks = 60
        e = np.where(rng.random(ticks) < 0.3, rng.choice(ext, ticks), rng.integers(-(2**31), 2**31, ticks)).tolist()
        ed = rng.integers(-(2**31), 2**31, ticks).tolist()
        cases.append((blk, rng.choice(ext, n).tolist(), e, ed))
    saturated = 0
    for (blk, x0, e, ed), (rows, over) in zip(cases, _run_c(driver, cases)):
        py_rows, py_over = _run_py(blk, x0, e, ed)
        np.testing.assert_array_equal(rows, py_rows)
        np.testing.assert_array_equal(over, py_over)
        saturated += int(over.sum())
    assert saturated > 0  # the extremes did reach the saturation paths


def test_pole_check_passes_the_hinf_blocks_and_refuses_poles_the_rounding_moves(hinf_blocks):
    for axis, abcd in hinf_blocks.items():
        e, ed = _error_input(seed=3)
        blk, _ = _hinf_fixed(abcd, e, ed)
        p = blk.check_poles(f"computed_torque outer loop of the {axis} (hinf)")
        rho = np.abs(np.linalg.eigvals(abcd[0])).max()
        assert p.radius < 1.0 and 0.0 < p.distance <= 0.1 * (1.0 - rho) == pytest.approx(p.bound)
        # a bound the rounding misses: refused, naming the law, the axis and the block
        with pytest.raises(ExportError, match=f"computed_torque outer loop of the {axis} \\(hinf\\): the quantised A"):
            blk.check_poles(f"computed_torque outer loop of the {axis} (hinf)", share=0.5 * p.distance / (1.0 - rho))
    # a pole 1e-10 inside the unit circle rounds onto it (LSB 2^-31 of the entry 1 - 1e-10): refused
    blk = FixedBlock.quantise([[1.0 - 1e-10]], [[1.0, 0.0]], [1.0], [0.0, 0.0], nx=[31], n_in=[31, 31], nv=31,
                              where="computed_torque outer loop of the elbow (lag)")  # fmt: skip
    assert blk.quantised()[0][0, 0] == 1.0
    match = "the elbow \\(lag\\): .*spectral radius 1, the design.s 0.9999999999.*inside the unit circle"
    with pytest.raises(ExportError, match=match):
        blk.check_poles("computed_torque outer loop of the elbow (lag)")
    # an order beyond the law's OUTER_MAX_ORDER
    n = OUTER_MAX_ORDER + 1
    match = f"the wrist: a state-space block of order {n}: .*at most {OUTER_MAX_ORDER} states"
    with pytest.raises(ExportError, match=match):
        FixedBlock.quantise(np.eye(n) * 0.5, np.ones((n, 2)), np.ones(n), [0.0, 0.0], nx=[31] * n, n_in=[31, 31],
                            nv=31, where="computed_torque outer loop of the wrist")  # fmt: skip


@needs_cc
def test_computed_torque_with_the_hinf_outer_loops_in_fixed_point(hinf_loops, tmp_path):
    """0.08 s of the paper's shoulder move (the acceleration towards the peak speed) with the H∞ outer loops on the
    rotary axes: the double emulator is the compiled step, the advisor's formats hold the blocks' states with the
    margin, no overflow, the C is the emulation bit for bit (make test) and in the loop (SIL), within the advisor's
    bound of the double step, and the tracking costs under a tenth of an encoder count."""
    sc = scaralab.load_scenario("examples/scenarios/shoulder_180_computed_torque.toml")
    sc = dataclasses.replace(sc, duration=SHORT, servo=replace(sc.servo, outer=OuterLoops(**hinf_loops)))
    law_ctrl, twin = LawController(), fixed_law("computed_torque").double()
    res = simulate_with_plant(sc, EnginePlant(sc), controller=Pair(law_ctrl, twin))
    rec = twin.records()
    assert np.array_equal(rec["current"], res.current_cmd) and np.array_equal(rec["model_torque"], res.torque_ff)
    assert np.all(np.abs(rec["x9"][:, :3]).max(axis=0) > 0)  # the blocks run on the rotary axes

    advice = advise_formats(sc)
    assert advice.overflows == 0
    blocks = advice.design.blocks
    assert [b.order if b is not None else 0 for b in blocks] == [10, 10, 10, 0]
    for j, b in enumerate(blocks[:3]):
        p = b.poles()
        assert p.ok and p.radius < 1.0
        for i in range(b.order):  # each state in the format the advisor sized for margin x its peak
            s = advice.signal(f"x{i}", j)
            assert b.nx[i] == s.frac and s.range >= s.margin * s.peak
    assert "x0" in {s.name for s in advice.signals} and "x10" not in {s.name for s in advice.signals}

    done = export_c(sc, tmp_path / "c", "fixed", formats=advice, vector_duration=0.05)
    run = subprocess.run(["make", "-C", str(done.folder), "test"], capture_output=True, text=True)
    assert run.returncode == 0 and "PASS: 200 servo samples" in run.stdout, run.stdout + run.stderr
    for line in run.stdout.splitlines():
        if "max |diff|/peak per axis:" in line:
            assert line.split(":")[-1].split() == ["0", "0", "0", "0"], line  # bit for bit
    source = (done.folder / "scaralab_servo.c").read_text()
    assert "static const int SS_N[4] = {10, 10, 10, 0};" in source and "sl_fx_ss_advance" in source

    sil = run_sil(sc, "fixed", formats=advice)
    diff = sil.difference_to_peak()
    for name, bound in advice.command_bound.items():
        assert diff[name] <= bound * (1 + 1e-9), (name, diff[name], bound)
    assert advice.command_bound["current"] < 1e-3
    fx, _ = check_formats(sc, advice.design)
    emu = fx.records()
    for name in ("current", "model_torque", "voltage"):
        assert np.array_equal(sil.c[name], emu[name]), name  # the C controller's closed loop is the emulation's
    assert not any(v.any() for v in fx.overflows.values())
    cost = advice.tracking_cost_counts[:3]
    assert np.all(np.abs(cost) < 0.1), cost
