"""Replays the contract cases' recorded inputs through each law's step with numba's JIT off (run by
test_law_contract.py as ``NUMBA_DISABLE_JIT=1 python _interpreted.py FOLDER``): the laws' pure Python source."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

assert os.environ.get("NUMBA_DISABLE_JIT") == "1", "run with NUMBA_DISABLE_JIT=1"

from test_law_contract import replay  # noqa: E402

from scaralab.control.laws import kernel_step  # noqa: E402

folder = Path(sys.argv[1])
for case_id, key in json.loads((folder / "cases.json").read_text()).items():
    arrays = dict(np.load(folder / f"{case_id}.npz"))
    icmd, tau, state = replay(kernel_step(key), arrays)
    np.savez(folder / f"{case_id}.out.npz", icmd=icmd, tau=tau, state=state)
