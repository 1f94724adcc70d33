"""The interface every control law implements once, in its own module (docs/architecture.md, "Adding a law").

A law is a :class:`ControlLaw` object: its name, the :class:`~scaralab.control.layout.Layout` of its per-axis gain
and state slots (from which its kernel's index constants are derived), the tables of
:class:`~scaralab.control.servo.ServoConfig` it reads (and, for a law beyond the shipped tables, its own parameter
record), packing from its parameters and the *nominal* robot it holds, its settled state at a pose, one compiled
step with the fixed signature of :data:`STEP_SIGNATURE`, its linear model at a pose as a python-control system with
named signals, and the hook for its C source. A law that lacks a capability raises :class:`LawCapabilityMissing`
where it is asked for: nothing falls back to another law.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np

from ...errors import ScaralabError
from ...model import kernels as _dynamics_kernels
from ...model.params import pack
from .. import blocks as _blocks
from ..blocks import low_pass_alpha
from ..layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_VEL_ALPHA,
    C_VEL_MEASURED,
    COMMON,
    G_EMFF,
    G_IMAX,
    G_KCI,
    G_KCP,
    G_KE,
    G_KT,
    G_VMAX,
    G_WMAX,
    N_CFG,
    S_IC,
    S_ICMD,
    Layout,
)

__all__ = [
    "ControlLaw",
    "LawCapabilityMissing",
    "STEP_SIGNATURE",
    "LINEAR_INPUTS",
    "source_digest",
    "safe_div",
    "axes_statespace",
]

#: The arguments of every law's compiled step, in order. The step advances ``state`` (4, n_state) in place and
#: leaves the current command in ``state[:, S_ICMD]`` [A] and the model torque in ``state[:, S_TAUFF]``.
STEP_SIGNATURE = (
    "cfg",  # (N_CFG,) global configuration (layout.C_*)
    "gains",  # (4, n_gains) the law's packed gains (its Layout)
    "nominal",  # packed nominal robot (model.params.pack)
    "state",  # (4, n_state) the law's state (its Layout)
    "q_meas",  # (4,) encoder positions, quantised
    "qd_meas",  # (4,) measured velocities (read only with cfg[C_VEL_MEASURED] = 1)
    "ref_q",  # (N, 4) reference positions; this sample's row is n
    "ref_qd",  # (N, 4) reference velocities
    "ref_qdd",  # (N, 4) reference accelerations
    "n",  # the row of this sample
    "work",  # (N_WORK, 4) scratch
)

#: Named inputs of every law's linear controller (per axis j): the position error e = q_ref − q_m, the velocity
#: estimate w, the reference velocity where the law subtracts it from w (qde) and where it feeds it forward (qdf),
#: and the low-passed reference acceleration f. Its outputs are the commands uc{j} (see ControlLaw.command_matrix).
LINEAR_INPUTS = ("e", "w", "qde", "qdf", "f")


_BLOCKS = Path(_blocks.__file__)
_DYNAMICS = Path(_dynamics_kernels.__file__)


class LawCapabilityMissing(ScaralabError, NotImplementedError):
    """A control law was asked for something it does not provide (a linear model, C code, ...)."""

    def __init__(self, law: str, capability: str, why: str = ""):
        self.law, self.capability = law, capability
        tail = f": {why}" if why else ""
        super().__init__(f"control law {law!r} provides no {capability}{tail}")


def source_digest(*files: str | Path) -> str:
    """A short digest of source files: part of a compiled variant's cache key, so numba never loads a loop compiled
    from an older version of a law's kernel (numba's own cache checks only the file of the cached function)."""
    h = hashlib.sha256()
    for f in files:
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:16]


def axes_statespace(blocks, ts: float, *, name: str, ff=None, output: str = "uc"):
    """The four axes' linear controller blocks as one discrete python-control ``StateSpace``, inputs
    :data:`LINEAR_INPUTS` × axes (``e0…e3, w0…w3, qde0…, qdf0…, f0…``), outputs ``{output}{j}``.

    ``blocks[j]`` = (A (n, n), B (n, 5), C (n,), D (5,)) of axis j over its own (e, w, qde, qdf, f); ``ff`` (4, 4),
    if given, adds ff @ (f0…f3) to the outputs (a feedforward across the axes)."""
    import control as ct  # imported here: python-control takes seconds to import, and the simulator never needs it

    n = sum(np.asarray(blk[0]).shape[0] for blk in blocks)
    a, b, c, d = np.zeros((n, n)), np.zeros((n, 20)), np.zeros((4, n)), np.zeros((4, 20))
    k = 0
    for j, (aj, bj, cj, dj) in enumerate(blocks):
        aj = np.asarray(aj, float)
        m = aj.shape[0] if aj.size else 0
        a[k : k + m, k : k + m] = aj.reshape(m, m)
        bj = np.asarray(bj, float).reshape(m, 5)
        for col in range(5):
            b[k : k + m, 4 * col + j] = bj[:, col]
            d[j, 4 * col + j] = np.asarray(dj, float).reshape(5)[col]
        c[j, k : k + m] = np.asarray(cj, float).reshape(m)
        k += m
    if ff is not None:
        d[:, 16:20] += ff
    inputs = [f"{s}{j}" for s in LINEAR_INPUTS for j in range(4)]
    return ct.ss(a, b, c, d, ts, inputs=inputs, outputs=[f"{output}{j}" for j in range(4)], name=name)


#: From how many frequencies on a block-diagonal A is solved block by block (below, finding the blocks costs more than
#: it saves: the refinements of the loop analysis ask for one frequency at a time).
BLOCK_SOLVE_POINTS = 64


def _state_blocks(a: np.ndarray) -> list[np.ndarray]:
    """The states of ``a`` grouped into its decoupled diagonal blocks (the connected components of the graph of
    its nonzero entries, up to a permutation): one group when A couples every state."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    count, label = connected_components(csr_matrix((a != 0.0) | (a.T != 0.0)), directed=False)
    return [np.flatnonzero(label == g) for g in range(count)]


def frequency_response(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, z: np.ndarray) -> np.ndarray:
    """C (zI − A)⁻¹ B + D of a discrete state-space model at each point of ``z``: (len(z), outputs, inputs).

    A block-diagonal A (a law's per-axis controllers: four blocks of four states for the cascade) is solved block
    by block, the same sum in another order: half the time of the 16-state solve on the studio's 700-point grid
    (tests/test_loops.py checks the two forms equal)."""
    z = np.asarray(z)
    n = a.shape[0]
    out = np.broadcast_to(d.astype(complex), (z.size, *d.shape)).copy()
    if n == 0:
        return out
    for idx in _state_blocks(a) if n > 4 and z.size >= BLOCK_SOLVE_POINTS else [np.arange(n)]:
        ab = a[np.ix_(idx, idx)]
        lhs = z[:, None, None] * np.eye(idx.size)[None] - ab[None]
        x = np.linalg.solve(lhs, np.broadcast_to(b[idx].astype(complex), (z.size, idx.size, b.shape[1])))
        out += c[:, idx][None] @ x
    return out


def safe_div(num, den) -> np.ndarray:
    """num / den where den ≠ 0, else 0 (an integrator with zero gain carries nothing)."""
    num, den = np.broadcast_arrays(np.asarray(num, float), np.asarray(den, float))
    return np.divide(num, den, out=np.zeros(num.shape), where=den != 0)


class ControlLaw:
    """Base class of the control laws. A subclass sets the class attributes and implements :meth:`pack_law`,
    :meth:`settle`, :meth:`step_function` and, where it has them, :meth:`linear_controller` and :meth:`c_source`.

    name : the registry name, what ``[servo] law = "…"`` selects
    title : one line for reports and ``--help``
    layout : :data:`~scaralab.control.layout.COMMON` extended by the law's own slots
    tables : the ServoConfig tables the law reads (``cascade``, ``computed_torque``, ``outer``, or
        ``params_key``); a scenario file's table for a law that is not selected is refused
    params_key, params_type : a law with parameters of its own: their ServoConfig.params key and record type
    kernel : the name of its compiled step; laws that share one (the independent and decoupled cascade) share
        one compiled loop variant
    kernel_files : the source files its compiled step is built from (the cache key's digest; the shared blocks and
        the dynamics kernels are added by :attr:`compiled_key`)
    tracks_velocity : the law tracks q̇_d by itself (the feedforward settings of a comparison do not apply)
    c_files : the C99 files of its step, in order (beside the law's module; the last one defines :attr:`c_entry`),
        read by :meth:`c_source`; none: the law has no C export
    pose_independent_feedback : the linear controller's feedback part (its inputs e and w) is the same at every
        pose (the tuner then builds it once per candidate; the contract suite checks the claim at two poses); a
        configuration can still make it pose-dependent (:meth:`feedback_independent_of_pose`)
    """

    name: str = ""
    title: str = ""
    layout: Layout = COMMON
    tables: tuple[str, ...] = ("cascade",)
    params_key: str | None = None
    params_type: type | None = None
    kernel: str = ""
    kernel_files: tuple[Path, ...] = ()
    tracks_velocity: bool = False
    pose_independent_feedback: bool = False
    c_files: tuple[Path, ...] = ()

    # --------------------------------------------------------------------------------------- what a law defines

    def step_function(self):
        """The compiled step (a numba dispatcher taking :data:`STEP_SIGNATURE`)."""
        raise LawCapabilityMissing(self.name, "compiled step")

    def pack_law(self, config, nominal, gains: np.ndarray) -> None:
        """Fill the law's own gain slots of ``gains`` (4, n_gains); the header is already filled."""

    def settle(self, config, nominal, gains: np.ndarray, state: np.ndarray, q: np.ndarray, hold: np.ndarray):
        """Preset ``state`` so the loops hold the pose ``q`` with the current command ``hold`` [A] (already in
        ``state[:, S_ICMD]``): the integrators carry whatever part of it the law does not supply by itself."""

    def feedback_independent_of_pose(self, config) -> bool:
        """The linear controller's feedback part is the same at every pose for ``config``
        (:attr:`pose_independent_feedback`, unless the configuration schedules gains over the pose)."""
        return self.pose_independent_feedback

    def linear_controller(self, config, nominal, q: np.ndarray):
        """The law at the servo rate, linearised at rest at ``q``, as a discrete python-control ``StateSpace``
        with inputs ``{e,w,qde,qdf,f}{j}`` (:data:`LINEAR_INPUTS`) and outputs ``uc{j}``, j = 0..3."""
        raise LawCapabilityMissing(self.name, "linear model", "loop analysis and tuning need one")

    def command_matrix(self, config, nominal, q: np.ndarray) -> np.ndarray:
        """N (4, 4) with current command c = N (uc + d) at rest at ``q`` (d: an input disturbance at uc): the
        identity for a law whose uc is the current command."""
        return np.eye(4)

    def c_source(self) -> str:
        """The law's C99 step (the code-export hook, :mod:`scaralab.codegen`): its :attr:`c_files`, which define
        :attr:`c_entry` on the names the export generates (the law's gains ``K_<SLOT>[4]``, its state fields, the
        configuration ``CFG_*``; docs/codegen.md). Checked tick for tick against the compiled step by the export's
        back-to-back tests (tests/test_codegen.py)."""
        if not self.c_files:
            raise LawCapabilityMissing(self.name, "C source", "no C export is written for it yet")
        return "\n".join(f"/* ---- {Path(f).name} ---- */\n{Path(f).read_text()}" for f in self.c_files)

    @property
    def c_entry(self) -> str:
        """The C function of one servo sample that :meth:`c_source` defines: ``sl_<kernel>_step``."""
        return f"sl_{self.kernel}_step"

    # --------------------------------------------------------------------------------------- shared machinery

    @functools.cached_property
    def compiled_key(self) -> str:
        """What the simulator's compiled loop variants are keyed by: the kernel name and a digest of its sources
        (read once per process)."""
        files = (*self.kernel_files, Path(__file__).with_name("__init__.py"), _BLOCKS, _DYNAMICS)
        return f"{self.kernel}:{source_digest(*files)}"

    def read_params(self, config):
        """The law's own parameter record from ``config.params`` (its default when absent)."""
        if self.params_type is None:
            return None
        got = config.params
        if got is None:
            return self.params_type()
        if not isinstance(got, self.params_type):
            raise ValueError(
                f"servo.params is a {type(got).__name__}: law {self.name!r} takes a {self.params_type.__name__}"
            )
        return got

    def pack(self, config, nominal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cfg, gains, nominal params) arrays for the compiled step; the nominal robot must have drives."""
        if nominal.drives is None:
            raise ValueError(f"robot {nominal.name!r} has no drives: the servo needs motor and encoder data")
        cfg = np.zeros(N_CFG)
        cfg[C_DT_SERVO] = config.servo_period
        cfg[C_DT_CURRENT] = config.base_period
        cfg[C_VEL_ALPHA] = low_pass_alpha(config.velocity_filter_hz, config.servo_period)
        cfg[C_ACC_ALPHA] = low_pass_alpha(config.acceleration_filter_hz, config.servo_period)
        cfg[C_IDEAL_CURRENT] = 1.0 if config.ideal_current_loop else 0.0
        cfg[C_ANTI_WINDUP] = 1.0 if config.anti_windup else 0.0
        cfg[C_VEL_MEASURED] = 0.0  # set by the caller that has a velocity sensor (ServoController.step, simulate)
        gains = np.zeros((4, self.layout.n_gains))
        for j, (cg, drive, lim) in enumerate(
            zip(config.cascade.as_tuple(), nominal.drives.as_tuple(), nominal.limits.as_tuple())
        ):
            m = drive.motor
            gains[j, G_KT], gains[j, G_KE] = m.torque_constant, m.back_emf
            gains[j, G_IMAX] = min(m.peak_current, lim.effort / m.torque_constant)
            gains[j, G_VMAX] = m.bus_voltage
            gains[j, G_WMAX] = config.speed_command_limit * lim.velocity
            gains[j, G_EMFF] = 1.0 if config.back_emf_feedforward else 0.0
            gains[j, G_KCP], gains[j, G_KCI] = cg.current_p, cg.current_i
        self.pack_law(config, nominal, gains)
        return cfg, gains, pack(nominal)

    def settled_state(self, config, nominal, gains, q, *, hold, voltage=None) -> np.ndarray:
        """The (4, n_state) state holding ``q`` with current command ``hold`` [A per axis] and the current-loop
        integrators holding ``voltage`` [V per axis] (default zero)."""
        state = np.zeros((4, self.layout.n_state))
        state[:, S_ICMD] = hold
        self.settle(config, nominal, gains, state, np.asarray(q, float), np.asarray(hold, float))
        if voltage is not None:
            state[:, S_IC] = safe_div(np.asarray(voltage, float), gains[:, G_KCI])
        return state

    def __repr__(self) -> str:
        return f"<control law {self.name!r}>"
