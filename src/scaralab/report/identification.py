"""An identification on disk: report.html / report.md (parameter table, torque fit, validation), parameters.json
and parameters.csv, figures. Every file is written atomically."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .._files import atomic_write_bytes, atomic_write_text
from ..identification import KEPT_NOMINAL, Identification, Validation
from ..identification.estimate import POORLY_CONDITIONED, POORLY_EXCITED
from ..model.records import JOINT_NAMES
from ..viz.page import Bullets, FigureRef, Heading, Para, Table, to_html, to_markdown

__all__ = ["identification_blocks", "write_identification_report"]


def _g(x: float) -> str:
    return f"{x:.6g}"


def _fit_rows(v: Validation) -> tuple[tuple[str, ...], ...]:
    rows = []
    for j, name in enumerate(JOINT_NAMES):
        unit = "N" if name == "z" else "N·m"
        rows.append((name, f"{_g(v.rms_torque[j])} {unit}", f"{_g(v.rms_error[j])} {unit}", f"{v.percent[j]:.3g} %"))
    return tuple(rows)


def identification_blocks(ident: Identification, *, validation: Validation | None = None, validation_name: str = ""):
    """The report's blocks (see :mod:`scaralab.viz.page`)."""
    proc = ident.processed
    how = (
        f"{proc.periods} period(s) averaged, the Fourier series up to {proc.cutoff_hz:.4g} Hz ({proc.harmonics} "
        f"harmonics), evaluated at {ident.samples} instants per axis"
        if proc.periods
        else f"zero-phase 4th-order Butterworth at {proc.cutoff_hz:.4g} Hz on positions, torques and every regressor "
        f"column, decimated to {ident.samples} samples per axis"
    )
    blocks = [
        Heading(f"Identification of {ident.nominal.name} from {ident.log_name}", 1),
        Para(
            "The dynamics are linear in 15 base parameters (τ = Y(q, q̇, q̈)·β, docs/identification.md): the "
            f"combinations the torques determine. Processing: {how}. Weighted least squares, each axis weighted by "
            "the inverse of its residual standard deviation; standard deviations from the weighted residual "
            "variance."
        ),
        Table(
            ("parameter", "unit", "nominal", "identified", "std", "relative std", "what it is"),
            tuple(
                (
                    r["name"],
                    r["unit"],
                    _g(r["nominal"]),
                    _g(r["identified"]),
                    _g(r["std"]),
                    f"{r['relative_std']:.2g}",
                    r["meaning"],
                )
                for r in ident.table()
            ),  # fmt: skip
            caption="Base parameters: nominal, identified, one standard deviation, and the standard deviation "
            "relative to max(|identified|, the value whose term is 1 % of its axis's peak torque)",
        ),
    ]
    blocks.append(
        Para(
            f"Excitation: the stacked regressor's condition number (each column scaled to unit norm) is "
            f"{ident.condition:.3g}; a log above {POORLY_CONDITIONED:g} is refused as poorly excited, and the largest "
            f"relative standard deviation is {max(r['relative_std'] for r in ident.table()):.2g} (refused above "
            f'{POORLY_EXCITED:g}; docs/identification.md, "Poorly excited logs").'
        )
    )
    for text in ident.warnings:
        blocks.append(Para(f"Warning: {text}. Accepted on request (allow_poorly_excited, --allow-poorly-excited)."))
    if ident.active_constraints:
        blocks.append(
            Para(
                "The least-squares estimate has no physical realisation; the estimate shown is the nearest one that "
                f"has, with these constraints active: {', '.join(ident.active_constraints)}."
            )
        )
    f_z, m_z, g = ident.beta[6], ident.beta[5], ident.nominal.gravity
    blocks += [
        Para(
            f"Z axis: F_z = {_g(f_z)} N against m_z·g = {_g(m_z * g)} N ({100 * (f_z / (m_z * g) - 1):+.3g} %; a "
            "counterbalance or a cable pulls when they differ). The identified robot's weight is m_z·g."
        ),
        Heading("What the identified robot file sets", 2),
        Bullets(tuple(f"{k}: {v}" for k, v in KEPT_NOMINAL.items())),
        Table(
            ("link", "mass [kg]", "centroid [m]", "centroidal inertia [kg·m²]"),
            tuple(
                (name, _g(link.mass), _g(link.com), _g(link.inertia))
                for name, link in zip(("shoulder", "elbow", "wrist"), ident.robot.links.as_tuple())
            ),
            caption="The identified robot's links (the masses as kept, or moved the least that makes it physical)",
        ),
        Heading("Torque fit on the identification log", 2),
        Table(("axis", "RMS torque", "RMS error", "error / RMS torque"), _fit_rows(ident.fit)),
        FigureRef("torque_fit", "Torques of the identification log (filtered) and of the identified model"),
    ]
    if validation is not None:
        blocks += [
            Heading(f"Validation on a second trajectory{': ' + validation_name if validation_name else ''}", 2),
            Para("The identified model's torques on a log it was not fitted to, processed alike."),
            Table(("axis", "RMS torque", "RMS error", "error / RMS torque"), _fit_rows(validation)),
            FigureRef("validation", "Torques of the validation log (filtered) and of the identified model"),
        ]
    return blocks


def write_identification_report(
    ident: Identification, out: str | os.PathLike, *, validation: Validation | None = None, validation_name: str = ""
) -> Path:
    """Write the report into the folder ``out``; returns the path of report.html."""
    from ..viz.identification_plots import plot_torque_fit
    from ..viz.plots import figure_png_svg_bytes

    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    figures = {"torque_fit": plot_torque_fit(ident.fit.measured, ident.fit.predicted, title="identification log")}
    if validation is not None:
        figures["validation"] = plot_torque_fit(validation.measured, validation.predicted, title="validation log")
    images = {}
    for name, fig in figures.items():
        png, svg = figure_png_svg_bytes(fig)
        atomic_write_bytes(out / "figures" / f"{name}.png", png)
        atomic_write_bytes(out / "figures" / f"{name}.svg", svg)
        images[name] = png
    rows = ident.table()
    doc = {"log": ident.log_name, "nominal_robot": ident.nominal.name, "parameters": rows,
           "active_constraints": list(ident.active_constraints), "warnings": list(ident.warnings),
           "condition": ident.condition, "condition_limit": POORLY_CONDITIONED,
           "cutoff_hz": ident.processed.cutoff_hz,
           "periods_averaged": ident.processed.periods, "samples_per_axis": ident.samples,
           "fit": {"rms_error": ident.fit.rms_error.tolist(), "rms_torque": ident.fit.rms_torque.tolist()}}  # fmt: skip
    if validation is not None:
        doc["validation"] = {"rms_error": validation.rms_error.tolist(), "rms_torque": validation.rms_torque.tolist()}
    atomic_write_text(out / "parameters.json", json.dumps(doc, indent=2) + "\n")
    header = "name,unit,nominal,identified,std,relative_std"
    lines = [header] + [
        f"{r['name']},{r['unit']},{r['nominal']!r},{r['identified']!r},{r['std']!r},{r['relative_std']!r}" for r in rows
    ]
    atomic_write_text(out / "parameters.csv", "\n".join(lines) + "\n")
    blocks = identification_blocks(ident, validation=validation, validation_name=validation_name)
    atomic_write_text(out / "report.md", to_markdown(blocks))
    html = to_html(blocks, images, title=f"Identification of {ident.nominal.name}")
    return atomic_write_text(out / "report.html", html)
