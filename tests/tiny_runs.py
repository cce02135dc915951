"""A tiny Meta-World dataset, the small training config and the method list that the training, evaluation
and reproduce tests share."""

from pathlib import Path

from wldm.config import load_config
from wldm.data.collect import CollectConfig, collect
from wldm.train import load_checkpoint

METHODS = ["wldm", "vbet", "vdt", "vima", "vip", "wldm_no_mi_plus", "wldm_no_mi_minus", "wldm_state_prior",
           "wldm_vdt", "wldm_vima"]


def small_cfg(tiny, out_dir, *extra):
    return load_config(
        "train",
        [
            "experiment=mw", "method=wldm",
            f"dataset={tiny}",
            f"out_dir={out_dir}",
            "model.hidden=32", "model.layers=1", "model.heads=2",
            "windows.video_frames=16", "windows.future_max=24", "windows.skill_max=4",
            "batch_size=128", "log.progress=false", "log.wandb=false", "log.every=5",
            "method.alpha1={kind: delayed, value: 1.0e-3, start: 1}",
            *extra,
        ],
    )


def model_state(run_dir):
    return load_checkpoint(Path(run_dir) / "last.pt")["model"]


def collect_tiny(out: Path) -> Path:
    """Three orders, one demonstration each, eight action bins."""
    cfg = CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8)
    return collect(cfg, out, progress=False)


def ddp_overrides(tiny, out_dir, method="wldm") -> list[str]:
    """Train overrides of a 3-step run that data-parallel processes and one process train alike (no dropout)."""
    return [
        "experiment=mw", f"method={method}", f"dataset={tiny}", f"out_dir={out_dir}",
        "model.hidden=32", "model.layers=1", "model.heads=2",
        "model.dropout=0.0",  # each process draws its own dropout masks: equal in distribution only
        "windows.video_frames=16", "windows.future_max=24", "windows.skill_max=4", "windows.per_video=4",
        "batch_size=50", "max_steps=3", "threads=1", "grad_clip=1.0",
        "log.progress=false", "log.wandb=false", "log.every=1",
    ] + (["method.alpha1=1.0e-3"] if method == "wldm" else [])
