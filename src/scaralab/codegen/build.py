"""Compiling an export with the system's C compiler and loading it with ctypes.

The library is compiled as the issue asks of the drive's code: ``cc -std=c99 -Wall -Wextra -Werror -pedantic -O2``
(plus ``-shared -fPIC`` for a library the host can load), so a warning is a refusal. :class:`CLibrary` mirrors the
generated state struct in ctypes from the same layout (:mod:`.names`), so the simulator can preset it (a settled
start) and read its commands without copies.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .constants import Precision
from .emit import CSources
from .errors import CompileFailed, CompilerMissing
from .names import fields

__all__ = ["C_FLAGS", "find_compiler", "compile_library", "CLibrary"]

#: the flags every export must compile under (the library adds -shared -fPIC)
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")


def find_compiler() -> str:
    """The C compiler: ``$CC`` if set, else ``cc`` on the PATH; refused (:class:`CompilerMissing`) without one."""
    cc = os.environ.get("CC") or "cc"
    path = shutil.which(cc)
    if path is None:
        raise CompilerMissing(f"no C compiler: {cc!r} is not on the PATH (set CC or install cc)")
    return path


def compile_library(sources: CSources, folder: str | os.PathLike, extra: dict[str, str] | None = None) -> Path:
    """Write ``sources`` into ``folder`` and compile them into a shared library there; its path. ``extra``: more C
    files (name → text) compiled into the same library under the same flags (the SIL period loop). A compiler
    diagnostic is a refusal (:class:`CompileFailed`, with the diagnostic)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / sources.header_name).write_text(sources.header)
    (folder / sources.source_name).write_text(sources.source)
    files = [str(folder / sources.source_name)]
    for name, text in (extra or {}).items():
        (folder / name).write_text(text)
        files.append(str(folder / name))
    lib = folder / f"lib{sources.prefix}.so"
    cmd = [find_compiler(), *C_FLAGS, "-shared", "-fPIC", "-o", str(lib), *files, "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise CompileFailed(f"{' '.join(cmd)} failed (exit {done.returncode}):\n{done.stderr.strip()}")
    return lib


class CLibrary:
    """A compiled export loaded with ctypes: its state (a ctypes mirror of the struct), ``init``, ``step`` and
    ``current_step`` on NumPy inputs (copied into fixed buffers of the export's types)."""

    def __init__(self, path: str | os.PathLike, sources: CSources):
        self.sources = sources
        self.precision = sources.precision
        real = ctypes.c_double if self.precision is Precision.DOUBLE else ctypes.c_float
        acc = ctypes.c_double if sources.accumulators is Precision.DOUBLE else ctypes.c_float
        self.real_dtype = self.precision.numpy
        layout = sources.law.layout
        self.fields = fields(layout.state)
        self.fixed = sources.fixed
        spec = []
        for f in self.fields:
            ctype = {"real": real, "pos": ctypes.c_double}.get(f.kind, acc)
            if self.fixed is not None:  # the fixed-point state: int32 in each field's format, the model torque double
                ctype = ctypes.c_double if f.name == "tauff" else ctypes.c_int32
            spec.append((f.name, ctype * f.count if f.array else ctype))
        axis = type("Axis", (ctypes.Structure,), {"_fields_": spec})
        state = type("State", (ctypes.Structure,), {"_fields_": [("axis", axis * 4)]})
        self._axis_type = axis
        self.state = state()
        self._lib = ctypes.CDLL(str(Path(path).resolve()))
        p = sources.prefix
        self._init = getattr(self._lib, f"{p}_init")
        self._step = getattr(self._lib, f"{p}_step")
        self._current = getattr(self._lib, f"{p}_current_step")
        pd, pr = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(real)
        ps = ctypes.POINTER(state)
        self._init.argtypes, self._init.restype = [ps], None
        self._step.argtypes, self._step.restype = [ps, pd, pr, pd, pr, pr, pr], None
        self._current.argtypes, self._current.restype = [ps, pr, pr, pr], None
        self._q_meas, self._q_ref = np.zeros(4), np.zeros(4)
        self._qd_meas, self._qd_ref, self._qdd_ref, self._i_out = (np.zeros(4, self.real_dtype) for _ in range(4))
        self._i_cmd, self._i_meas, self._v = (np.zeros(4, self.real_dtype) for _ in range(3))
        self._pstate = ctypes.pointer(self.state)
        self._step_args = (
            self._pstate,
            self._q_meas.ctypes.data_as(pd),
            self._qd_meas.ctypes.data_as(pr),
            self._q_ref.ctypes.data_as(pd),
            self._qd_ref.ctypes.data_as(pr),
            self._qdd_ref.ctypes.data_as(pr),
            self._i_out.ctypes.data_as(pr),
        )
        self._current_args = (self._pstate, *(a.ctypes.data_as(pr) for a in (self._i_cmd, self._i_meas, self._v)))
        raw = np.frombuffer(self.state, dtype=np.uint8)
        stride = ctypes.sizeof(axis)

        def view(name, dtype=self.real_dtype):
            return np.ndarray((4,), dtype, buffer=raw, offset=getattr(axis, name).offset, strides=(stride,))

        self._raw = raw
        if self.fixed is None:
            self._icmd, self._tauff, self._west = view("icmd"), view("tauff"), view("west")
        else:
            self._icmd, self._tauff, self._west = (
                view("icmd", np.int32),
                view("tauff", np.float64),
                view("west", np.int32),
            )
            self._load = getattr(self._lib, f"{p}_load")
            self._load.argtypes, self._load.restype = [ps, pd, ctypes.c_int], None

    def function(self, name: str):
        """The library's C function ``name`` (a ctypes function: set its argtypes before calling it)."""
        return getattr(self._lib, name)

    @property
    def state_pointer(self):
        """A ctypes pointer to the state struct (what the library's functions take as ``s``)."""
        return self._pstate

    def _real(self, v: np.ndarray, signal: str) -> np.ndarray:
        return v if self.fixed is None else np.ldexp(v.astype(float), -self.fixed.frac[signal])

    @property
    def current_command(self) -> np.ndarray:
        """The latest current command [A] (a view of the state in double and float32)."""
        return self._real(self._icmd, "i")

    @property
    def model_torque(self) -> np.ndarray:
        """The latest model torque [N·m, N] (a view of the state)."""
        return self._tauff

    @property
    def velocity_estimate(self) -> np.ndarray:
        """The latest velocity estimate [rad/s, m/s] (a view of the state in double and float32)."""
        return self._real(self._west, "west")

    def init(self) -> None:
        """``<prefix>_init``: the drive just enabled."""
        self._init(self._pstate)

    def load_state(self, state: np.ndarray) -> None:
        """Set the C state from a law's (4, n_state) state array (rounded to the export's type; in fixed point by
        ``<prefix>_load``, which rounds each field to its format)."""
        state = np.asarray(state, float)
        if self.fixed is not None:
            flat = np.ascontiguousarray(state, dtype=float)
            self._load(self._pstate, flat.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), int(state.shape[1]))
            return
        for j in range(4):
            ax = self.state.axis[j]
            for f in self.fields:
                if f.array:
                    arr = getattr(ax, f.name)
                    for k, slot in enumerate(f.slots):
                        arr[k] = state[j, slot]
                else:
                    setattr(ax, f.name, state[j, f.slots[0]])

    def read_state(self) -> np.ndarray:
        """The C state as a law's (4, n_state) state array (in fixed point each field's integer in SI units)."""
        out = np.zeros((4, self.sources.law.layout.n_state))
        for j in range(4):
            ax = self.state.axis[j]
            for f in self.fields:
                if f.array:
                    out[j, list(f.slots)] = list(getattr(ax, f.name))
                else:
                    out[j, f.slots[0]] = getattr(ax, f.name)
        if self.fixed is not None:
            for f in self.fields:
                sig = self.fixed.spec.field_format.get(f.name)
                if sig is not None:
                    out[:, f.slots[0]] = np.ldexp(out[:, f.slots[0]], -self.fixed.frac[sig])
                elif f.array and f.name == "x" and self.fixed.spec.block_states:  # state i in the format of x<i>
                    for k, slot in enumerate(f.slots):
                        out[:, slot] = np.ldexp(out[:, slot], -self.fixed.frac[f"x{k}"])
        return out

    def step(self, q_meas, qd_meas, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """``<prefix>_step``: the current command [A] (a view, valid until the next step)."""
        self._q_meas[:] = q_meas
        self._qd_meas[:] = qd_meas
        self._q_ref[:] = q_ref
        self._qd_ref[:] = qd_ref
        self._qdd_ref[:] = qdd_ref
        self._step(*self._step_args)
        return self._i_out

    def current_step(self, i_cmd, i_meas) -> np.ndarray:
        """``<prefix>_current_step``: the voltage command [V] (a view, valid until the next call)."""
        self._i_cmd[:] = i_cmd
        self._i_meas[:] = i_meas
        self._current(*self._current_args)
        return self._v
