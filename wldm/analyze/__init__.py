"""``wldm analyze``: what an evaluation or a checkpoint says beyond its score.

- ``turns``: per task, how often it was done once its turn came, by demanded first task and by what a
  missed turn did instead (:mod:`wldm.analyze.turns`, over evaluations' ``results.json``);
- ``kl``: where WL-DM's KL sits in ``h_v``, per dimension (:mod:`wldm.analyze.kl`);
- ``probes``: what ``h_v`` says of the current, next and previous task, by linear probes
  (:mod:`wldm.analyze.probes`).
"""

from __future__ import annotations

ANALYSES = {"turns": "wldm.analyze.turns", "kl": "wldm.analyze.kl", "probes": "wldm.analyze.probes"}


def main(argv: list[str]) -> int:
    """Runs the analysis ``argv[0]`` with the rest of ``argv`` as its arguments."""
    import importlib

    if not argv or argv[0] not in ANALYSES:
        raise ValueError(f"wldm analyze needs one of {', '.join(ANALYSES)}, got {argv[:1] or 'nothing'}; "
                         f"`wldm analyze NAME --help` gives its arguments")
    return importlib.import_module(ANALYSES[argv[0]]).main(argv[1:])
