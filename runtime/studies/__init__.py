"""Studies: many runs of one scenario (parameter grids, Monte Carlo) and their result table.

The layer works on plain scenario dicts and never parses or runs a scenario itself: what checks a
case and what runs one are the caller's (``flexlink.runtime.scenario.sweep`` passes its own, module-level
functions, so that Dask can send them to worker processes by reference).

- ``paths``: dotted scenario paths on dicts (``get_path``, ``apply_override``) and the ``--vary`` /
  ``--perturb`` specifications;
- ``cases``: the grid crossed with seeded Monte-Carlo draws, every case checked before anything runs;
- ``execute``: the cases in chunks on a Dask cluster (a ``LocalCluster`` by default, or a scheduler's
  address);
- ``table``: a run's summary flattened to a row, the rows as a pandas table with the study's metadata.
"""

from .cases import cases
from .execute import check_chunk_size, local_cluster, run_chunk, run_study, study_result
from .paths import apply_override, get_path, parse_perturb, parse_vary
from .table import StudyResult, flatten_summary

__all__ = [
    "StudyResult",
    "apply_override",
    "cases",
    "check_chunk_size",
    "flatten_summary",
    "get_path",
    "local_cluster",
    "parse_perturb",
    "parse_vary",
    "run_chunk",
    "run_study",
    "study_result",
]
