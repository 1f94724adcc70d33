"""The control laws, one module each, behind one interface (:class:`~scaralab.control.laws.base.ControlLaw`).

:data:`LAWS` is the registry: a law is added by its module and one entry in ``_REGISTERED`` below (and one entry
in the contract suite's list, ``tests/contract/laws.py``). ``[servo] law = "…"`` in a scenario file and
``ServoConfig(law="…")`` select a law by its name.

The simulator's compiled loop calls :func:`law_step` with the law's kernel key, a compile-time constant of each
compiled variant; at compile time it resolves to that law's own step (and only that law's code is compiled into the
variant), at run time in the interpreter it calls the law's compiled step.
"""

from __future__ import annotations

from types import MappingProxyType

from numba.core import types
from numba.core.errors import TypingError
from numba.extending import overload

from .base import LINEAR_INPUTS, STEP_SIGNATURE, ControlLaw, LawCapabilityMissing
from .cascade import DECOUPLED_FEEDFORWARD, INDEPENDENT
from .computed_torque import COMPUTED_TORQUE
from .dob import DISTURBANCE_OBSERVER

__all__ = [
    "ControlLaw",
    "LawCapabilityMissing",
    "LAWS",
    "STEP_SIGNATURE",
    "LINEAR_INPUTS",
    "get_law",
    "law_names",
    "law_step",
    "kernel_step",
]

# one line per law: its registration
_REGISTERED: tuple[ControlLaw, ...] = (
    INDEPENDENT,
    DECOUPLED_FEEDFORWARD,
    COMPUTED_TORQUE,
    DISTURBANCE_OBSERVER,
)

#: name → law, in registration order (read-only).
LAWS = MappingProxyType({law.name: law for law in _REGISTERED})
_KERNELS = MappingProxyType({law.compiled_key: law for law in _REGISTERED})


def law_names() -> tuple[str, ...]:
    return tuple(LAWS)


def get_law(name: str) -> ControlLaw:
    """The registered law ``name``; an unknown name is refused with the laws that exist."""
    if isinstance(name, ControlLaw):
        return name
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(f"law = {name!r}: no such control law; the laws are {', '.join(LAWS)}") from None


def kernel_step(key: str):
    """The compiled step of the kernel ``key`` (a law's :attr:`~ControlLaw.compiled_key`)."""
    try:
        return _KERNELS[key].step_function()
    except KeyError:
        raise ValueError(f"no control-law kernel {key!r}: the kernels are {', '.join(_KERNELS)}") from None


def law_step(key, cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    """One servo sample of the law whose kernel key is ``key`` (base.STEP_SIGNATURE after it). In compiled code
    ``key`` must be a compile-time constant: the call becomes that law's step."""
    kernel_step(key)(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work)


@overload(law_step, prefer_literal=True, inline="always")
def _law_step_compiled(key, cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    if not isinstance(key, types.StringLiteral):
        raise TypingError("law_step: the kernel key must be a compile-time constant string")
    step = kernel_step(key.literal_value)

    def impl(key, cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
        step(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work)

    return impl
