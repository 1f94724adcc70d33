"""Monte-Carlo and grid sweeps over scenarios: sweep files, the batched compiled engine, resumable chunked
output, Dask scale-out (see ``docs/sweeps.md``)."""

from .driver import SweepResult, sweep
from .rerun import rerun
from .spec import Design, Parameter, SweepSpec, design, load_sweep, sample_seed, sweep_from_dict
from .store import SweepFolderError

__all__ = [
    "sweep",
    "SweepResult",
    "SweepSpec",
    "Parameter",
    "Design",
    "design",
    "load_sweep",
    "sweep_from_dict",
    "sample_seed",
    "rerun",
    "SweepFolderError",
]
