"""Digests of a dataset's demonstrations, to find where two collections of the same settings part.

The dataset hash (:func:`wldm.data.storage.content_hash` of the manifest) says *whether* two datasets
differ; these digests say *where*: which demonstration, and at which step its recorded data first
differs. The k-means bins (``("skill", "cluster")``) are left out: they follow from the actions.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from tensordict import TensorDict

DERIVED_KEYS = (("skill", "cluster"), "episode", "step")  # not recorded by the expert: bins and indices
STEP_PREFIX = 8  # hex digits kept of each step's digest


def _step_bytes(steps: TensorDict, keys: list) -> list[bytes]:
    """Each step's recorded values (``keys`` in order) as bytes."""
    columns = [steps[k].reshape(steps.shape[0], -1).contiguous() for k in keys]
    return [b"".join(c[t].numpy().tobytes() for c in columns) for t in range(steps.shape[0])]


def demonstration_digests(path: str | Path) -> dict[str, dict]:
    """``{"<combo>/<episode seed>": {"length", "sha256", "steps"}}`` of the dataset at ``path``: ``sha256``
    over the demonstration's recorded values, ``steps`` the first digits of each step's digest."""
    from wldm.data import load_dataset

    data = load_dataset(path, verify=True)
    keys = sorted((k for k in data.steps.keys(True, True) if k not in DERIVED_KEYS), key=str)
    combos = data.meta["combos"]
    out = {}
    for ep in range(data.episodes.shape[0]):
        start, length = int(data.episodes["start"][ep]), int(data.episodes["length"][ep])
        per_step = _step_bytes(data.steps[start : start + length], keys)
        name = f"{combos[int(data.episodes['combo'][ep])]}/{int(data.episodes['seed'][ep])}"
        out[name] = {"length": length, "sha256": hashlib.sha256(b"".join(per_step)).hexdigest(),
                     "steps": [hashlib.sha256(b).hexdigest()[:STEP_PREFIX] for b in per_step]}
    return out


def differences(reference: dict[str, dict], digests: dict[str, dict]) -> list[str]:
    """What differs between two :func:`demonstration_digests`: a line per demonstration that is missing,
    extra, or differs (with its first differing step); empty if they agree."""
    lines = [f"{name}: missing" for name in reference if name not in digests]
    lines += [f"{name}: not in the reference" for name in digests if name not in reference]
    for name, ref in reference.items():
        mine = digests.get(name)
        if mine is None or mine["sha256"] == ref["sha256"]:
            continue
        where = ""
        if ref.get("steps") and mine.get("steps"):
            first = next((t for t, (a, b) in enumerate(zip(ref["steps"], mine["steps"])) if a != b),
                         min(len(ref["steps"]), len(mine["steps"])))
            where = f" from step {first} on"
        lines.append(f"{name}: differs{where} ({ref['length']} steps in the reference, {mine['length']} here)")
    return lines


__all__ = ["demonstration_digests", "differences"]
