"""The batched engine: many runs inside one compiled call, spread over the cores.

``numba.prange`` runs one worker per thread; worker w takes runs w, w + W, w + 2W, … of the batch (the runs of a
sweep chunk cost about the same, so this static interleave balances the load without a shared counter). Each run
is the engine's :func:`scaralab.sim.engine.run_loop` on its own rows of the stacked parameter arrays, followed by
:func:`scaralab.analysis.metrics_kernel.metrics_kernel` on the worker's record buffer, so a run here gives the
same bits as ``simulate`` + ``run_metrics`` of the same scenario (same source, same order of operations; checked
by ``tests/test_sweeps.py``).

The loop is compiled once per control-law kernel, with or without the safety functions (as in
:mod:`scaralab.sim.engine`; the plant model is a run-time argument), on first use, and cached on disk by numba.
"""

from __future__ import annotations

import functools
import threading

import numba as nb
import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from ..analysis import metrics_kernel as metrics_kernel_module
from ..analysis.metrics_kernel import N_AXIS_METRICS, N_TOOL_METRICS, N_TRIG, metrics_kernel, reference_trig
from ..model.params import N_PARAMS
from ..sim import engine
from ..sim.engine import CC_I, CC_Q, CC_TAU, N_CC, N_PLANT, run_loop

__all__ = ["BatchArrays", "run_batch", "batch_cache_present"]

_N_PL = 4 * N_PLANT
#: serialises the parallel launches of one process: numba's default (workqueue) threading layer aborts when two
#: threads launch parallel kernels at once, as two tasks of a multi-threaded Dask worker would
_LAUNCH = threading.Lock()


def _compile_batch_for(safe: bool, law: str):
    """The batch loop of a control law's kernel key, with or without the drive safety functions (``safe``); the plant
    model is a run-time argument (``model``: every run of a batch has the same). In a safety variant each run gets
    its own safety arrays (rows of SCFG, SST, SEV) and the worker's copies of the reference (RQ, RQD, RQDD: the loop
    overwrites them with the reference each axis follows); the metrics measure the error from the planned reference,
    as ``run_metrics`` of a ``simulate`` result does. A plain variant is passed one-row placeholders it never
    reads. ``compact`` (always True: the compact record layout) is a run-time argument, not the constant ``True``
    written into the call: a constant reaches the loop variant as a literal type, a signature of its own, so every
    variant that single runs also use was compiled twice (once for ``simulate``'s run-time False, once for the
    batch's literal True); passed in, it is the same ``bool`` signature, compiled once and loaded by both."""

    # fmt: off
    def batch(PT, PL, PLANT, CFG, GAINS, NOM, STATE, X, T, REFQ, REFQD, REFQDD, TRIG, ref_idx, DIST, dist_idx, n_servo,
              ratio, substeps, delay, h, RUNAWAY, quanta, lengths, move_end, settle, REC, OUT, TOOL, FAIL, NDONE,
              SCFG, SST, SEV, RQ, RQD, RQDD, SSTATE, model, compact):
        n_workers = REC.shape[0]
        n_runs = PT.shape[0]
        for w in nb.prange(n_workers):
            rec = REC[w]
            for r in range(w, n_runs, n_workers):
                pt = to_fixed_tuple(PT[r], N_PARAMS)
                pl = to_fixed_tuple(PL[r], _N_PL)
                n = n_servo[r]
                ri = ref_idx[r]
                di = dist_idx[r]
                k = n * ratio[r]
                s = r if safe else 0
                if safe:
                    rq, rqd, rqdd = RQ[w, :n], RQD[w, :n], RQDD[w, :n]
                    rq[:] = REFQ[ri, :n]
                    rqd[:] = REFQD[ri, :n]
                    rqdd[:] = REFQDD[ri, :n]
                else:
                    rq, rqd, rqdd = REFQ[ri, :n], REFQD[ri, :n], REFQDD[ri, :n]
                NDONE[r] = run_loop(pt, pl, PLANT[r], CFG[r], GAINS[r], NOM[r], STATE[r], X[r], rq, rqd, rqdd,
                                    DIST[di, :k], ratio[r], substeps[r], delay[r], h[r], RUNAWAY[r], rec[:n], FAIL[r],
                                    model, safe, law, compact, SCFG[s], SST[s], SEV[s], SSTATE[w if safe else 0, :n])
                if FAIL[r, 0] == 0.0:
                    metrics_kernel(T[ri, :n], REFQ[ri, :n], rec[:n, CC_Q, :], rec[:n, CC_TAU, :], rec[:n, CC_I, :],
                                   TRIG[ri, :n], quanta[r], lengths[r], move_end[r], settle[0], settle[1], settle[2],
                                   OUT[r], TOOL[r])
    # fmt: on

    # the batch loop calls run_loop and metrics_kernel, whose files numba's cache of this function does not check
    sources = engine.source_digest(engine.__file__, engine.sk.__file__, metrics_kernel_module.__file__)
    engine._own_cache_name(batch, "safety" if safe else "plain", law, sources)
    return nb.njit(cache=True, nogil=True, parallel=True)(batch)


@functools.lru_cache(maxsize=None)
def compiled_batch(model: int, law: str):
    """The batch loop of a plant model (only its safety part selects the variant) and a law's kernel key, built on
    first use (only what a sweep uses is compiled)."""
    return _compile_batch_for(engine.is_safety_model(model), str(law))


def batch_cache_present() -> bool:
    """Whether numba's disk cache holds a compiled batch loop (the first sweep on a machine compiles it)."""
    from pathlib import Path

    cache = Path(engine.numba_cache_dir() or Path(__file__).with_name("__pycache__"))
    return any(cache.rglob("kernel._compile_batch_for.locals.batch_*.nbi"))


class BatchArrays:
    """Stacked engine inputs of runs that share one plant model (rows = runs), filled by :meth:`add`.

    References and disturbance signals are stored once per distinct array (``ref_key`` names a shared reference;
    all-zero disturbances share one slot), padded to the longest run.
    """

    def __init__(self, model: int, law: str):
        self.model = model
        self.law = law
        self.runs: list = []
        self.ref_of_run: list[int] = []
        self.dist_of_run: list[int] = []
        self._refs: list = []
        self._ref_keys: dict = {}
        self._dists: list[np.ndarray] = []
        self._zero_dist: int | None = None

    def __len__(self) -> int:
        return len(self.runs)

    def add(self, run, *, ref_key=None, quanta, lengths, move_end: float) -> int:
        """Append a :class:`scaralab.sim.simulate.PreparedRun`; returns its row."""
        if run.model != self.model or run.law != self.law:
            raise ValueError(
                f"run has plant model {run.model} and law kernel {run.law!r}, this batch holds model {self.model} "
                f"and {self.law!r}"
            )
        key = ref_key if ref_key is not None else ("run", len(self.runs))
        if key not in self._ref_keys:
            self._ref_keys[key] = len(self._refs)
            self._refs.append((run.t, run.ref_q, run.ref_qd, run.ref_qdd))
        self.ref_of_run.append(self._ref_keys[key])
        if run.scenario.conditions.disturbance.is_zero:
            if self._zero_dist is None:
                self._zero_dist = len(self._dists)
                self._dists.append(run.dist)
            self.dist_of_run.append(self._zero_dist)
        else:
            self.dist_of_run.append(len(self._dists))
            self._dists.append(run.dist)
        self.runs.append((run, np.asarray(quanta, float), np.asarray(lengths, float), float(move_end)))
        return len(self.runs) - 1

    def execute(self, settle: tuple[float, float, float], *, workers: int | None = None):
        """Run every row; returns (metrics (R, 4, 13), tool (R, 2), fail (R, 4), n_done (R,), safety) where
        ``safety`` is, for a safety variant, each row's :class:`scaralab.sim.safety.SafetyArrays` after the run
        (its events), else None."""
        n = len(self.runs)
        runs = [r[0] for r in self.runs]
        t_max = max(r.n_servo for r in runs)
        k_max = max(d.shape[0] for d in self._dists)

        def pad(arrs, length):
            out = np.zeros((len(arrs), length) + arrs[0].shape[1:])
            for i, a in enumerate(arrs):
                out[i, : a.shape[0]] = a
            return out

        T = pad([r[0] for r in self._refs], t_max)
        REFQ, REFQD, REFQDD = (pad([r[i] for r in self._refs], t_max) for i in (1, 2, 3))
        TRIG = np.zeros((len(self._refs), t_max, N_TRIG))
        for i, r in enumerate(self._refs):  # the reference's trigonometry, once per reference
            reference_trig(r[1], TRIG[i, : r[1].shape[0]])
        DIST = pad(self._dists, k_max)
        w = nb.config.NUMBA_NUM_THREADS if workers is None else max(1, min(int(workers), nb.config.NUMBA_NUM_THREADS))
        w = min(w, n)
        REC = np.zeros((w, t_max, N_CC, 4))
        OUT = np.full((n, 4, N_AXIS_METRICS), np.nan)
        TOOL = np.full((n, N_TOOL_METRICS), np.nan)
        FAIL = np.zeros((n, 4))
        NDONE = np.zeros(n, dtype=np.int64)
        # fmt: off
        args = (
            np.array([r.pt for r in runs]), np.array([r.pl for r in runs]), np.stack([r.plant for r in runs]),
            np.stack([r.cfg for r in runs]), np.stack([r.gains for r in runs]), np.stack([r.p_nom for r in runs]),
            np.stack([r.state for r in runs]), np.stack([r.x for r in runs]), T, REFQ, REFQD, REFQDD, TRIG,
            np.array(self.ref_of_run, dtype=np.int64), DIST, np.array(self.dist_of_run, dtype=np.int64),
            np.array([r.n_servo for r in runs], dtype=np.int64), np.array([r.ratio for r in runs], dtype=np.int64),
            np.array([r.substeps for r in runs], dtype=np.int64), np.array([r.delay for r in runs], dtype=np.int64),
            np.array([r.h for r in runs]), np.stack([r.runaway for r in runs]),
            np.stack([r[1] for r in self.runs]), np.stack([r[2] for r in self.runs]),
            np.array([r[3] for r in self.runs]), np.array(settle, dtype=float), REC, OUT, TOOL, FAIL, NDONE,
        )
        # fmt: on
        safety = None
        if engine.is_safety_model(self.model):
            safety = [r.safety.copy() for r in runs]
            # fmt: off
            args += (np.stack([a.scfg for a in safety]), np.stack([a.sst for a in safety]),
                     np.stack([a.sev for a in safety]), np.zeros((w, t_max, 4)), np.zeros((w, t_max, 4)),
                     np.zeros((w, t_max, 4)), np.zeros((w, t_max, 4)))
            # fmt: on
        else:  # placeholders the plain variant never reads (SSTATE sliced [0, :n], so as long as the runs)
            one = np.zeros((1, 1, 1))
            args += (one, one, one, one, one, one, np.zeros((1, t_max, 4)))
        with _LAUNCH:  # one parallel launch at a time per process (numba's workqueue layer is not reentrant)
            previous = nb.get_num_threads()
            nb.set_num_threads(w)  # per calling thread
            try:
                run_batch(self.model, self.law, *args)
            finally:
                nb.set_num_threads(previous)
        if safety is not None:
            for i, a in enumerate(safety):
                a.sst, a.sev = args[-6][i], args[-5][i]
        return OUT, TOOL, FAIL, NDONE, safety


def run_batch(model: int, law: str, *args) -> None:
    """Call the compiled batch loop of ``model`` and ``law`` (arguments as built by :meth:`BatchArrays.execute`)."""
    batch = compiled_batch(model, law)
    with engine.first_compile(batch):
        batch(*args, model, True)
