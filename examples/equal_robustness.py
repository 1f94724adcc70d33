"""The paper's comparison at equal robustness (docs/tuning.md): the cascade and computed torque each tuned by
scaralab.tune to the same spec, then run on the paper's two moves under the realistic conditions.

    python examples/equal_robustness.py [OUT.json]

Prints the peak errors and the ratios independent ÷ controller per rotary axis, and writes them as JSON.
"""

from __future__ import annotations

import json
import sys
import time

import scaralab
from scaralab.experiments.equal_robustness import equal_robustness


def main(argv: list[str]) -> int:
    t = time.perf_counter()
    er = equal_robustness(scaralab.paper_robot())
    wall = time.perf_counter() - t
    print(f"spec: {er.spec.describe()}; conditions: {er.conditions}; {wall:.0f} s")
    for name, tuned in er.tuned.items():
        c = tuned.certificate
        print(f"{name}: certificate {'passed' if c.passed else 'FAILED'}; binding: "
              + "; ".join(f"{b.axis} {b.constraint} {b.value:.3g}" for b in tuned.binding[:3]))  # fmt: skip
    for row in er.rows():
        cells = "  ".join(f"{a}: {row[f'{a} peak [rad]']:.3g} rad ({row[f'{a} ratio']:.3g}x)"
                          for a in ("shoulder", "elbow", "wrist"))  # fmt: skip
        print(f"{row['move']:20s} {row['controller']:22s} {cells}")
    if len(argv) > 1:
        out = {"spec": er.spec.to_dict(), "conditions": er.conditions, "wall_s": wall, "rows": er.rows(),
               "tuned": {k: v.rows() for k, v in er.tuned.items()}}  # fmt: skip
        with open(argv[1], "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
