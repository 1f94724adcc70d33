"""Built-in robots: the paper's Table 3 wafer handler.

Values from the paper (He, Mai et al., IEEE Access 7, 2019, Table 3) are marked "Table 3"; every other value is an
assumption of the project, recorded with its reasoning in :data:`PAPER_ROBOT_ASSUMPTIONS` (and printed by
``scaralab info``).
"""

from __future__ import annotations

from types import MappingProxyType

from .friction import with_lugre_friction
from .records import (
    Drive,
    Drives,
    Encoder,
    Friction,
    JointLimit,
    Limits,
    Link,
    Links,
    Motor,
    Robot,
    ZAxis,
)

__all__ = ["paper_robot", "PAPER_ROBOT_ASSUMPTIONS", "PAPER_ROBOT_SOURCES"]

#: Field path → where its value comes from (values taken from the paper).
PAPER_ROBOT_SOURCES = MappingProxyType(
    {
        "links.*.length": "Table 3, R_i = 0.25 m each",
        "links.*.com": "Table 3, L_i = 0.073, 0.090, 0.110 m (centroid from the proximal joint, Fig. 2)",
        "links.*.inertia": "Table 3, I_i = 0.065, 0.056, 0.011 kg·m², taken as centroidal about the vertical axis "
        "(I3 = 0.011 < m3·L3² = 0.0166 kg·m² rules out an inertia about the joint)",
        "links.*.mass": "Table 3, m_i = 6.32, 5.51, 1.37 kg",
    }
)

#: Field path → reasoning for every value the paper does not give.
PAPER_ROBOT_ASSUMPTIONS = MappingProxyType(
    {
        "z_axis.moving_mass": "25 kg: the 13.2 kg arm plus an assumed 11.8 kg carriage with the three direct-drive "
        "motors' housings; the paper gives no Z data",
        "z_axis.stroke": "0.35 m: a 25-slot FOUP at 10 mm pitch (SEMI E47.1) spans 0.24 m, plus approach and lift "
        "margins",
        "limits.shoulder.position": "±3.3 rad (±189°): the paper's 0 → 180° shoulder move must fit with margin",
        "limits.elbow.position": "±3.05 rad (±175°): folds nearly flat (wrist over the shoulder) without reaching the "
        "θE = ±π singularity",
        "limits.wrist.position": "±3.3 rad: as the shoulder",
        "limits.z.position": "[0, 0.35] m: the whole stroke",
        "limits.*.velocity": "6, 8, 10 rad/s and 0.5 m/s: typical of direct-drive wafer handlers (about 1 rev/s)",
        "limits.*.acceleration": "30, 40, 60 rad/s² and 5 m/s²: within the torque limits below at full extension",
        "limits.*.effort": "60, 24, 4.5 N·m and 600 N: the drives' peak torques; sized for the Table 3 inertias "
        "(M11 ≈ 1.3 kg·m² extended: 30 rad/s² needs ≈ 40 N·m; M22 ≈ 0.29 kg·m² at 40 rad/s² "
        "≈ 12 N·m; M33 ≈ 0.028 kg·m² at 60 rad/s² ≈ 1.7 N·m); Z lifts 25 kg at 5 m/s² above "
        "gravity with margin",
        "payload": "none (empty blade): the paper's experiments state no wafer; "
        "use Robot.with_payload(Payload.wafer(...))",
        "rated_payload": "1.0 kg: a blade-mounted 300 mm wafer (0.128 kg) with a generous margin for end effectors",
        "gravity": "standard gravity 9.80665 m/s²",
        "drives.*.motor.torque_constant": "3.0, 0.8, 0.15 N·m/A and 100 N/A: with the Table 2 speed-loop gain "
        "P = 80 A·s/rad shared by all axes, the torque constant is what scales each "
        "axis' loop to its inertia. Chosen so that the independent-joint speed loops "
        "stay stable (checked in simulation at extended, folded and mid poses with "
        "quantised encoders) against the smallest effective inertia 1/(M⁻¹)_jj "
        "(0.30, 0.044, 0.012 kg·m² extended), i.e. about 180–1000 rad/s; larger "
        "constants make the coupled elbow and wrist loops oscillate",
        "drives.*.motor.back_emf": "equal to the torque constant (SI, DC-equivalent model)",
        "drives.*.motor.resistance": "1.2, 0.8, 0.8, 3.0 Ω: typical of direct-drive windings for these constants",
        "drives.*.motor.inductance": "2.4, 1.6, 1.6, 6 mH: electrical time constant L/R = 2 ms on every axis, "
        "so the Table 2 current PI (P = 10 V/A, I = 500 /s read as an integral rate: zero at 500 rad/s) "
        "cancels the winding's pole, as the usual design does (K_p/K_i = L/R), and the loop closes at "
        "P/L = 4.2, 6.3, 6.3 and 1.7·10³ rad/s, well above the speed loop",
        "drives.*.motor.rotor_inertia": "0.004, 0.002, 0.0004 kg·m² and 0 kg (forcer included in z_axis.moving_mass), "
        "in addition to the Table 3 link inertias",
        "drives.*.motor.peak_current": "20, 30, 30, 6 A: peak torque = the effort limit",
        "drives.*.motor.continuous_current": "8, 12, 12, 3 A: about 40 % of peak",
        "drives.*.motor.bus_voltage": "320 V: a rectified 230 V mains DC bus",
        "drives.*.encoder.counts": "4·10⁶ counts/rev on the rotary axes (paper §V); 10⁷ counts/m (0.1 µm) on Z",
        "drives.*.friction": "viscous 0.05, 0.04, 0.01 N·m·s/rad and 5 N·s/m; Coulomb 0.3, 0.2, 0.05 N·m and 10 N; "
        "Stribeck 0.1, 0.05, 0.02 N·m and 5 N below 0.01 rad/s (m/s): bearing friction of "
        "direct-drive joints (no gears)",
        "drives.*.friction.model": "lugre (scaralab.model.friction): σ0 = breakaway / 20 µrad (5 µm on Z), "
        "σ1 = 2·0.05·√(σ0·M_jj) at the extended pose: 2.0·10⁴, 1.25·10⁴, 3.5·10³ N·m/rad and 3·10⁶ N/m; 16, 6.0, "
        "0.99 N·m·s/rad and 866 N·s/m. At rest the smoothed map's tanh would act as 400, 250, 70 N·m·s/rad of damping "
        "and hide a marginal loop (docs/simulation.md, 'Friction models')",
    }
)


def paper_robot(*, drives: bool = True, friction: str = "lugre") -> Robot:
    """The direct-drive wafer-handling SCARA robot of the paper (Table 3 links, assumed Z axis, limits and drives).

    ``drives=False`` gives the bare Table 3 rigid-body model (no motors: no rotor inertias), as the paper's
    equations describe it. ``friction``: the drives' Coulomb/Stribeck friction model, ``"lugre"`` (the default: the
    bristle parameters of :func:`~scaralab.model.friction.with_lugre_friction`, ``PROVENANCE``) or ``"smoothed"``
    (the tanh map, the default before issue 20: at rest it acts as 70–400 N·m·s/rad of damping).
    """
    if friction not in ("lugre", "smoothed"):
        raise ValueError(f'friction = {friction!r}: must be "lugre" or "smoothed"')
    robot = Robot(
        name="paper-table3",
        links=Links(
            shoulder=Link(length=0.25, com=0.073, inertia=0.065, mass=6.32),
            elbow=Link(length=0.25, com=0.090, inertia=0.056, mass=5.51),
            wrist=Link(length=0.25, com=0.110, inertia=0.011, mass=1.37),
        ),
        z_axis=ZAxis(moving_mass=25.0, stroke=0.35),
        limits=Limits(
            shoulder=JointLimit(position=(-3.3, 3.3), velocity=6.0, acceleration=30.0, effort=60.0),
            elbow=JointLimit(position=(-3.05, 3.05), velocity=8.0, acceleration=40.0, effort=24.0),
            wrist=JointLimit(position=(-3.3, 3.3), velocity=10.0, acceleration=60.0, effort=4.5),
            z=JointLimit(position=(0.0, 0.35), velocity=0.5, acceleration=5.0, effort=600.0),
        ),
        rated_payload=1.0,
        drives=Drives(
            shoulder=_drive(3.0, 1.2, 2.4e-3, 0.004, 20.0, 8.0, 4e6, 0.05, 0.3, 0.1),
            elbow=_drive(0.8, 0.8, 1.6e-3, 0.002, 30.0, 12.0, 4e6, 0.04, 0.2, 0.05),
            wrist=_drive(0.15, 0.8, 1.6e-3, 0.0004, 30.0, 12.0, 4e6, 0.01, 0.05, 0.02),
            z=_drive(100.0, 3.0, 6e-3, 0.0, 6.0, 3.0, 1e7, 5.0, 10.0, 5.0),
        ),
    )
    if not drives:
        return robot.model_copy(update={"drives": None})
    return with_lugre_friction(robot) if friction == "lugre" else robot


def _drive(kt, r, ind, rotor, ipk, icont, counts, visc, coul, strib) -> Drive:
    return Drive(
        motor=Motor(
            torque_constant=kt,
            back_emf=kt,
            resistance=r,
            inductance=ind,
            rotor_inertia=rotor,
            peak_current=ipk,
            continuous_current=icont,
            bus_voltage=320.0,
        ),
        encoder=Encoder(counts=counts),
        friction=Friction(viscous=visc, coulomb=coul, stribeck=strib, stribeck_velocity=0.01, smoothing_velocity=1e-3),
    )
