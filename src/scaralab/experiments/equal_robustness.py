"""The paper's comparison at equal robustness: each controller tuned by :func:`scaralab.tune` to the same
specification over the same plants, then run on the paper's two moves under the fairness rule.

The reproduction's headline compares the controllers at Table 2's gains (as the project reads them), whose
independent cascade has a gain margin of a fraction of a dB at the extended pose with one sample of delay, and
computed torque matched to it by bandwidth. Here every controller is instead tuned to the same spec
(:class:`~scaralab.tuning.TuningSpec`, default GM ≥ 8 dB, PM ≥ 45°, M_s ≤ 1.6 at 72 plants):

* the independent cascade and the decoupled cascade share the tuned cascade's feedback gains. The decoupling
  feedforward changes no loop, so the pair differs only in the decoupling, the fairness rule's pair. Both get the
  velocity feedforward.
* computed torque gets its tuned PD outer loops.

Conditions: the reproduction's realistic ones (quantised encoders, estimated velocity, friction, one servo sample
of computation delay, the seeded model mismatch), the same for every run.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..analysis.metrics import run_metrics
from ..control.servo import ServoConfig
from ..model.records import JOINT_NAMES, Robot
from ..sim.batch import simulate_many
from ..sim.simulate import SimulationDiverged
from ..tuning import TuningResult, TuningSpec, tune
from .paper import ReproductionSpec, _scenario, paper_moves, realistic_conditions

__all__ = ["EqualRobustness", "equal_robustness", "CONTROLLERS"]

#: the controllers compared, and the law each runs
CONTROLLERS = {"independent": "independent", "decoupled_feedforward": "decoupled_feedforward",
               "computed_torque": "computed_torque"}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class EqualRobustness:
    """The tuned controllers, their runs' peak errors [rad, m for z] and the ratios independent ÷ controller."""

    spec: TuningSpec
    tuned: dict[str, TuningResult]
    peaks: dict[str, dict[str, np.ndarray]]  # move -> controller -> (4,)
    conditions: str

    def ratios(self, move: str) -> dict[str, np.ndarray]:
        """independent ÷ controller per axis (the reproduction's conventions: x ÷ 0 = inf, 0 ÷ 0 = NaN)."""
        base = self.peaks[move]["independent"]
        out = {}
        for c, p in self.peaks[move].items():
            if c != "independent":
                safe = np.where(p > 0, p, 1.0)
                out[c] = np.where(p > 0, base / safe, np.where(base > 0, np.inf, np.nan))
        return out

    def rows(self) -> list[dict]:
        out = []
        for move, per in self.peaks.items():
            r = self.ratios(move)
            for c, p in per.items():
                row = {"move": move, "controller": c}
                for j, a in enumerate(JOINT_NAMES[:3]):
                    row[f"{a} peak [rad]"] = float(p[j])
                    row[f"{a} ratio"] = float(r[c][j]) if c in r else 1.0
                out.append(row)
        return out


def equal_robustness(robot: Robot, spec: TuningSpec | None = None, *,
                     reproduction: ReproductionSpec | None = None) -> EqualRobustness:  # fmt: skip
    """Tune the cascade and computed torque to ``spec`` (default: the default spec with the reproduction's delay)
    and run the three controllers on the paper's two moves (module docstring)."""
    rep = ReproductionSpec() if reproduction is None else reproduction
    spec = TuningSpec(delay_samples=rep.delay_samples) if spec is None else spec
    moves = paper_moves(robot, settle_time=rep.settle_time)
    cond = realistic_conditions(rep)
    base_servo = ServoConfig(acceleration_filter_hz=rep.acceleration_filter_hz)
    seed_sc = _scenario(moves[0], robot, base_servo, cond, rep.mismatch, rep.seed, "equal-robustness")
    tuned = {
        "cascade": tune(seed_sc, spec, law="independent"),
        "computed_torque": tune(seed_sc, spec, law="computed_torque"),
    }
    casc = tuned["cascade"].config.cascade
    vff = {n: getattr(casc, n).model_copy(update={"velocity_feedforward": 1.0}) for n in JOINT_NAMES}
    casc = casc.model_validate(vff)
    servos = {
        "independent": tuned["cascade"].config.model_copy(update={"law": "independent", "cascade": casc}),
        "decoupled_feedforward": tuned["cascade"].config.model_copy(
            update={"law": "decoupled_feedforward", "cascade": casc}
        ),
        "computed_torque": tuned["computed_torque"].config,
    }
    scenarios, keys = [], []
    for mv in moves:
        for c, servo in servos.items():
            scenarios.append(_scenario(mv, robot, servo, cond, rep.mismatch, rep.seed, f"{mv.name}-{c}-tuned"))
            keys.append((mv, c))
    results = simulate_many(scenarios)
    for (mv, c), res in zip(keys, results):
        if isinstance(res, SimulationDiverged):
            raise res
    peaks: dict[str, dict[str, np.ndarray]] = {}
    for (mv, c), res in zip(keys, results):
        m = run_metrics(res, robot, move_end=mv.move_time)
        peaks.setdefault(mv.name, {})[c] = np.array([m.axes[a].peak_error_rad for a in JOINT_NAMES])
    return EqualRobustness(spec, tuned, peaks, "realistic (quantised encoders, estimated velocity, friction, "
                           f"{rep.delay_samples} sample(s) of delay, seeded model mismatch)")  # fmt: skip
