"""Evaluations kept apart from their runs (``stored_evals``, e.g. committed to git): a row's seed whose every
evaluation is among them is read back instead of trained, so a table can gather seeds that earlier commands,
sessions or machines trained and whose run directories are gone."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from wldm.eval.evaluate import EvalReport

# what the row's training config fixes (the frames it trained on, the video length) or only names (the label)
_NOT_COMPARED = frozenset({"label", "frames", "video_frames"})


@dataclass
class StoredEvaluation:
    """One evaluation's ``results.json`` (:meth:`EvalReport.save`), wherever it now lies."""

    path: Path
    saved: dict

    @property
    def provenance(self) -> dict:
        return self.saved["provenance"]

    def report(self, label: str) -> EvalReport:
        """The report, named ``label`` (a label fixes no episode)."""
        return EvalReport.from_saved(self.saved).relabel(label)


def check_folders(folders: list[str | Path]) -> None:
    """Refuses ``folders`` that are not a list of existing folders."""
    if (isinstance(folders, (str, Path)) or not isinstance(folders, Sequence)
            or not all(isinstance(f, (str, Path)) for f in folders)):
        raise ValueError(f"stored_evals must be a list of folders, got {folders!r}")
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise ValueError(f"stored_evals: {folder} is not a folder; expected folders of evaluations' "
                             f"results.json files")


def load_stored(folders: list[str | Path]) -> list[StoredEvaluation]:
    """Every evaluation under ``folders`` (``*.json`` files, recursively, that hold an evaluation's episodes and
    the provenance of a trained checkpoint; other JSON files are skipped); a missing folder raises."""
    check_folders(folders)
    found = []
    for folder in map(Path, folders):
        for path in sorted(folder.rglob("*.json")):
            try:
                saved = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                continue
            provenance = saved.get("provenance") if isinstance(saved, dict) else None
            if (isinstance(provenance, dict) and "episodes" in saved and "train_config" in provenance
                    and "protocol" in provenance):
                found.append(StoredEvaluation(path, saved))
    return found


def _protocol(protocol: dict, named_combos: Mapping[str, Sequence[str]]) -> dict:
    """What is compared of an evaluation's ``protocol``: its combinations as a list, a split's name
    (``test``, ``train``: how a table row records them) resolved by ``named_combos`` (how ``wldm eval``
    records them)."""
    compared = {k: v for k, v in protocol.items() if k not in _NOT_COMPARED}
    combos = compared.get("combos")
    if isinstance(combos, str):
        compared["combos"] = list(named_combos.get(combos, [combos]))
    elif combos is not None:
        compared["combos"] = list(combos)
    return compared


def find_stored(stored: list[StoredEvaluation], cfg: DictConfig, dataset_hash: str, seed: int,
                protocol: dict, named_combos: Mapping[str, Sequence[str]] | None = None) -> StoredEvaluation | None:
    """The evaluation in ``stored`` of a checkpoint that trained what ``cfg`` trains (the same config, length,
    training seed and data by its hash), evaluated under ``protocol`` (as the provenance records it; the
    label is not compared; ``named_combos``: the combinations of the data's ``test`` and ``train`` splits,
    to compare a split's name with its list) on the same data; ``None`` if there is none. Two such
    evaluations of different checkpoints (e.g. trained on two machines, whose float rounding differs) raise
    ``ValueError``: which one is the row's is the user's choice, by the folders given."""
    from wldm.reproduce.specs import LENGTH_KEYS
    from wldm.train import config_differences

    length = {k: cfg.get(k) for k in LENGTH_KEYS}
    named = dict(named_combos or {})
    want = _protocol(protocol, named)
    hits: dict[str, StoredEvaluation] = {}
    for ev in stored:
        p = ev.provenance
        if (p.get("dataset_hash") != dataset_hash or p.get("trained_dataset_hash") != dataset_hash
                or p.get("seed") != seed or _protocol(p["protocol"], named) != want):
            continue
        trained = p["train_config"]
        if {k: trained.get(k) for k in LENGTH_KEYS} != length or config_differences(trained, cfg):
            continue
        hits.setdefault(p.get("checkpoint_sha256", str(ev.path)), ev)  # copies of one evaluation count once
    if len(hits) > 1:
        paths = ", ".join(str(ev.path) for ev in hits.values())
        raise ValueError(f"stored_evals: evaluations of {len(hits)} different checkpoints match the same row, "
                         f"seed and protocol ({paths}); expected one (give only the folder of the run you mean)")
    return next(iter(hits.values()), None)
