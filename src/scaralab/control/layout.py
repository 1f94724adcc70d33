"""Index layouts of the flat arrays that the compiled controller kernels read, derived from named slots.

Every control law (:mod:`scaralab.control.laws`) declares its per-axis gain and state slots by name in a
:class:`Layout`; the index constants its kernel reads are looked up from that declaration, never typed by hand. All
layouts begin with the same header (:data:`COMMON`): the slots that the simulator, the current loop and the drive
safety functions read whatever the law — the drive data and current-loop gains, the sensing memories (velocity
estimate, filtered reference acceleration), the current command and the feedforward torque. The global
configuration ``cfg[C_*]`` is the same for every law.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Layout",
    "COMMON",
    "N_CFG",
    "N_WORK",
    "C_DT_SERVO",
    "C_DT_CURRENT",
    "C_VEL_ALPHA",
    "C_ACC_ALPHA",
    "C_IDEAL_CURRENT",
    "C_ANTI_WINDUP",
    "C_VEL_MEASURED",
]


@dataclass(frozen=True)
class Layout:
    """Named per-axis slots of a law's ``gains[axis, :]`` and ``state[axis, :]`` rows.

    ``gains`` and ``state`` are (name, unit or meaning) pairs; the index of a slot is its position. Build a law's
    layout with :meth:`extend` on :data:`COMMON`, so the header slots keep their indices.
    """

    gains: tuple[tuple[str, str], ...]
    state: tuple[tuple[str, str], ...]

    def __post_init__(self):
        for what, slots in (("gain", self.gains), ("state", self.state)):
            names = [n for n, _ in slots]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"layout declares the {what} slot(s) {', '.join(dup)} twice")

    def extend(self, *, gains=(), state=()) -> "Layout":
        """This layout followed by more slots."""
        return Layout(self.gains + tuple(gains), self.state + tuple(state))

    def g(self, name: str) -> int:
        """Index of the gain slot ``name``."""
        for i, (n, _) in enumerate(self.gains):
            if n == name:
                return i
        raise KeyError(f"no gain slot {name!r}: the layout has {', '.join(n for n, _ in self.gains)}")

    def s(self, name: str) -> int:
        """Index of the state slot ``name``."""
        for i, (n, _) in enumerate(self.state):
            if n == name:
                return i
        raise KeyError(f"no state slot {name!r}: the layout has {', '.join(n for n, _ in self.state)}")

    @property
    def n_gains(self) -> int:
        return len(self.gains)

    @property
    def n_state(self) -> int:
        return len(self.state)


#: The header of every law's layout (what the engine, the current loop and the safety functions read).
COMMON = Layout(
    gains=(
        ("kt", "nominal torque constant [N·m/A or N/A]"),
        ("ke", "nominal back-EMF constant for the voltage feedforward [V·s/rad or V·s/m]"),
        ("imax", "current command limit [A]"),
        ("vmax", "voltage limit [V]"),
        ("wmax", "speed command limit [rad/s or m/s]"),
        ("emff", "back-EMF feedforward on (1) or off (0)"),
        ("current_p", "current PI proportional gain [V/A]"),
        ("current_i", "current PI integral gain [V/(A·s)]"),
    ),
    state=(
        ("init", "0 until the first servo sample"),
        ("qprev", "previous measured position"),
        ("west", "velocity estimate"),
        ("accf", "low-passed reference acceleration"),
        ("ic", "current-loop integral"),
        ("icmd", "latest current command of the servo loop [A]"),
        ("tauff", "latest model torque (feedforward or computed torque) [N·m or N]"),
    ),
)

G_KT = COMMON.g("kt")
G_KE = COMMON.g("ke")
G_IMAX = COMMON.g("imax")
G_VMAX = COMMON.g("vmax")
G_WMAX = COMMON.g("wmax")
G_EMFF = COMMON.g("emff")
G_KCP = COMMON.g("current_p")
G_KCI = COMMON.g("current_i")
S_INIT = COMMON.s("init")
S_QPREV = COMMON.s("qprev")
S_WEST = COMMON.s("west")
S_ACCF = COMMON.s("accf")
S_IC = COMMON.s("ic")
S_ICMD = COMMON.s("icmd")
S_TAUFF = COMMON.s("tauff")

# global controller configuration: cfg[C_*] (the same for every law)
C_DT_SERVO = 0
C_DT_CURRENT = 1
C_VEL_ALPHA = 2  # velocity-estimate low-pass coefficient per servo sample (1 = plain difference)
C_ACC_ALPHA = 3  # acceleration-feedforward low-pass coefficient per servo sample (1 = no filter)
C_IDEAL_CURRENT = 4  # 1: current follows its command instantly
C_ANTI_WINDUP = 5  # 1: conditional integration in every PI/PID; 0: integrators always integrate
C_VEL_MEASURED = 6  # 1: the velocity is measured (qd_meas, unfiltered); 0: estimated from encoder differences
N_CFG = 7

#: rows of the (N_WORK, 4) scratch every law's step gets (rows 0–2: model inputs and torque; 3…: a law's own)
N_WORK = 6
