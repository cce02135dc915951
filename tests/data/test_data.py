import json
from pathlib import Path

import pytest
import torch

from wldm.data.collect import CollectConfig, collect
from wldm.data.dataset import load_dataset
from wldm.data.storage import DatasetIntegrityError
from wldm.data.windows import IGNORE_INDEX
from wldm.envs import make_env
from wldm.envs.tasks import METAWORLD
from wldm.video import subsample_indices

COMBOS = ["DOWB", "ODWB"]  # one training and one held-out combination


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "mw"
    cfg = CollectConfig(combos=COMBOS, demos_per_combo=2, workers=2, n_clusters=8, seed=1)
    return collect(cfg, out, progress=False)


@pytest.fixture(scope="module")
def ds(dataset_dir):
    return load_dataset(dataset_dir)


def test_round_trip_meta_and_split(ds):
    assert ds.meta["combos"] == COMBOS and ds.meta["demos_per_combo"] == {"DOWB": 2, "ODWB": 2}
    assert ds.meta["split"] == {"train": ["DOWB"], "test": ["ODWB"]}
    assert len(ds.train) == 2 and len(ds.test) == 2
    train_tasks = {METAWORLD.format(t.tolist()) for t in ds.train.episodes["tasks"]}
    test_tasks = {METAWORLD.format(t.tolist()) for t in ds.test.episodes["tasks"]}
    assert train_tasks == {"DOWB"} and test_tasks == {"ODWB"} and not train_tasks & test_tasks
    assert ds.steps.shape[0] == ds.meta["n_steps"] == int(ds.episodes["length"].sum())
    for key in ("config", "seed", "wldm_version", "hash", "manifest"):
        assert key in ds.meta
    assert "DOWB" in ds.summary() and ds.hash in ds.summary()


def test_every_kept_demo_completed_its_tasks_in_order(ds):
    for split in (ds.train, ds.test):
        for i in range(len(split)):
            ep = split.episode(i)
            assert ep["next", "success_count"][-1].item() == 4
            assert ep["step"].tolist() == list(range(ep.shape[0]))
            assert ep["current_task"][0].item() == split.episodes["tasks"][i][0].item()


def test_stored_demo_replays_exactly_from_its_seed(ds):
    """Actions replayed open loop in the env of the stored episode seed reproduce the stored observations."""
    i = 1
    ep = ds.train.episode(i)
    combo = METAWORLD.format(ds.train.episodes["tasks"][i].tolist())
    env = make_env(tasks=combo, episode_plan=[(combo, int(ds.train.episodes["seed"][i]))])
    td = env.reset()
    assert torch.equal(td["observation"], ep["observation"][0])
    for t in range(50):
        td["action"] = ep["action"][t]
        td = env.step(td)
        assert torch.equal(td["next", "observation"], ep["observation"][t + 1])
        td = td["next"]
    env.close()


def test_cluster_ids_are_nearest_centres(ds):
    actions = ds.steps["action"][:]
    nearest = torch.cdist(actions, ds.kmeans.centers).argmin(-1)
    assert torch.equal(ds.steps["skill", "cluster"][:], nearest)
    assert ds.kmeans.n_clusters == 8
    offsets = ds.kmeans.offsets(actions)
    assert torch.allclose(ds.kmeans.centers[nearest] + offsets, actions)


def test_window_shapes_masks_and_alignment(ds):
    sampler = ds.train.sampler(16, seed=0, window=20, video_frames=12, future_min=20, future_max=40, skill_max=6)
    b = next(iter(sampler))
    assert b["observation"].shape == (16, 20, 20) and b["action"].shape == (16, 20, 4)
    assert b["demo", "video"].shape == (16, 12, 20) and b["future", "video"].shape == (16, 41, 20)
    assert b["skill", "target"].shape == (16, 6)
    t, ep = b["meta", "t"], b["meta", "episode"]
    lengths = ds.train.episodes["length"][ep]
    # the window ends at t and is left-padded before the demo starts
    assert torch.equal(b["mask"].sum(-1), torch.clamp(t + 1, max=20))
    # the future segment starts at t: its first frame is the window's last observation
    assert torch.equal(b["future", "video"][:, 0], b["observation"][:, -1])
    # ... and holds L+1 frames, clipped at the demo's end
    expected = torch.minimum(b["future", "length"] + 1, lengths - t)
    assert torch.equal(b["future", "mask"].sum(-1), expected)
    # skill targets start at x_t: the cluster of the window's last action
    assert torch.equal(b["skill", "target"][:, 0], b["skill", "cluster"][:, -1])
    assert ((b["skill", "target"] == IGNORE_INDEX) == ~b["skill", "target_mask"]).all()
    # each sample's stored steps really are steps t-19..t of its episode
    for j in range(4):
        e = ds.train.episode(int(ep[j]))
        T0 = int(t[j])
        valid = b["mask"][j]
        window = e["observation"][max(0, T0 - 19) : T0 + 1]
        assert torch.equal(b["observation"][j][valid], window)
        future = e["observation"][T0 : T0 + 41][: int(b["future", "mask"][j].sum())]
        assert torch.equal(b["future", "video"][j][b["future", "mask"][j]], future)
        idx = torch.as_tensor(subsample_indices(e.shape[0], 12))
        assert torch.equal(b["demo", "video"][j], e["observation"][idx])
        assert torch.equal(b["demo", "tasks"][j], ds.train.episodes["tasks"][int(ep[j])])


def test_window_padding_at_the_start_of_a_demo(ds):
    sampler = ds.train.sampler(2, seed=0)
    b = sampler.gather(torch.tensor([0, 1]), torch.tensor([0, 5]), torch.Generator().manual_seed(0))
    assert b["mask"][0].tolist() == [False] * 19 + [True]
    assert b["mask"][1].sum() == 6 and not b["observation"][1, :14].any()
    assert (b["skill", "cluster"][0, :19] == IGNORE_INDEX).all()


def test_sampling_is_seeded_and_covers_each_step_once_per_epoch(ds):
    a = next(iter(ds.train.sampler(32, seed=3)))
    b = next(iter(ds.train.sampler(32, seed=3)))
    c = next(iter(ds.train.sampler(32, seed=4)))
    assert (a == b).all() and not torch.equal(a["meta", "t"], c["meta", "t"])
    sampler = ds.train.sampler(256, seed=0)
    seen = torch.cat([torch.stack([x["meta", "episode"], x["meta", "t"]], -1) for x in sampler])
    assert seen.shape[0] == ds.train.n_steps and torch.unique(seen, dim=0).shape[0] == ds.train.n_steps
    first_epoch = seen
    second = torch.cat([torch.stack([x["meta", "episode"], x["meta", "t"]], -1) for x in sampler])
    assert not torch.equal(first_epoch, second), "epochs must reshuffle"


def test_demo_videos_for_evaluation(ds):
    videos = ds.test.demo_videos(frames="state", combo="ODWB")
    assert len(videos) == 2 and videos[0][1].tolist() == [1, 0, 3, 2]
    with pytest.raises(ValueError, match="frames"):
        ds.test.demo_videos(frames="pixels")


def test_task_frames_are_the_one_hot_of_each_steps_task_in_every_video(ds):
    """``frames="task"``: the demonstration video and the future segment hold, frame by frame, the one-hot of the
    task of the step they show; read in order they spell the demonstration's task order."""
    sampler = ds.train.sampler(16, seed=0, window=20, video_frames=12, future_min=20, future_max=40, frames="task")
    b = next(iter(sampler))
    video, v_mask = b["demo", "video"], b["demo", "mask"]  # [B, 12, 4], [B, 12]
    assert video.shape == (16, 12, 4) and video.dtype == torch.float32
    assert torch.equal(video.sum(-1), v_mask.float())  # one task per valid frame, zeros past the mask
    steps, starts = ds.train.steps, ds.train.episodes["start"]
    for i in range(16):
        e, t = int(b["meta", "episode"][i]), int(b["meta", "t"][i])
        demo = ds.train.episode(e)
        idx = torch.as_tensor(subsample_indices(len(demo), 12))
        assert torch.equal(video[i, : idx.numel()].argmax(-1), demo["current_task"][idx])
        seen = torch.unique_consecutive(video[i, v_mask[i]].argmax(-1))
        assert torch.equal(seen, b["demo", "tasks"][i])
        # the future segment starts at the anchor's own step: f_t is the one-hot of the task at t
        assert int(b["future", "video"][i, 0].argmax()) == int(steps["current_task"][int(starts[e]) + t])
        assert int(b["future", "video"][i, 0].argmax()) == int(b["current_task"][i, -1])
    frames, tasks = ds.test.demo_videos(frames="task", combo="ODWB")[0]
    assert frames.shape[1:] == (4,) and torch.equal(torch.unique_consecutive(frames.argmax(-1)), tasks)
    with pytest.raises(ValueError, match="frames must be one of"):
        ds.train.sampler(4, frames="task_ids")


def test_tampered_or_truncated_files_raise(dataset_dir, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(dataset_dir, copy)
    target = copy / "steps" / "action.memmap"
    data = bytearray(target.read_bytes())
    data[10] ^= 0xFF
    target.write_bytes(bytes(data))
    with pytest.raises(DatasetIntegrityError, match="modified"):
        load_dataset(copy)
    target.write_bytes(bytes(data[:-16]))
    with pytest.raises(DatasetIntegrityError, match="truncated"):
        load_dataset(copy, verify="size")
    (copy / "meta.json").unlink()
    with pytest.raises(DatasetIntegrityError, match="not a complete wldm dataset"):
        load_dataset(copy)


@pytest.mark.parametrize("edit", [
    {"seed": 12345},  # its seed
    {"config": {"demos_per_combo": 99}},  # its collection settings
    {"split": {"train": [], "test": []}},
])
def test_an_edited_meta_json_is_refused(dataset_dir, tmp_path, edit):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(dataset_dir, copy)
    meta = json.loads((copy / "meta.json").read_text())
    (copy / "meta.json").write_text(json.dumps(meta | edit))
    with pytest.raises(DatasetIntegrityError, match="meta.json was edited after the dataset was written"):
        load_dataset(copy)


def test_a_meta_json_whose_hash_is_not_its_manifests_is_refused(dataset_dir, tmp_path):
    import shutil

    from wldm.data.storage import write_meta

    copy = tmp_path / "copy"
    shutil.copytree(dataset_dir, copy)
    meta = json.loads((copy / "meta.json").read_text())
    write_meta(copy, meta | {"hash": "0" * 64})  # a consistent digest, but a hash another dataset has
    with pytest.raises(DatasetIntegrityError, match="is not the hash of its manifest"):
        load_dataset(copy)
    write_meta(copy, meta | {"format_version": 1})
    with pytest.raises(DatasetIntegrityError, match="dataset format 1, this wldm reads 2"):
        load_dataset(copy)
    write_meta(copy, {k: v for k, v in meta.items() if k != "meta_sha256"})  # rewritten as it was: it loads
    assert load_dataset(copy).hash == meta["hash"]


def test_existing_dataset_is_not_overwritten(dataset_dir):
    with pytest.raises(FileExistsError):
        collect(CollectConfig(combos=COMBOS, demos_per_combo=2, workers=1), dataset_dir, progress=False)


def test_interrupted_collection_leaves_nothing_complete_and_resumes(tmp_path, monkeypatch):
    import wldm.data.collect as collect_mod

    out = tmp_path / "mw"
    cfg = CollectConfig(combos=["BDOW", "WDBO"], demos_per_combo=1, workers=1, n_clusters=4)

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    real_consolidate = collect_mod.consolidate
    monkeypatch.setattr(collect_mod, "consolidate", boom)
    with pytest.raises(KeyboardInterrupt):
        collect(cfg, out, progress=False)
    assert not out.exists() and (tmp_path / ".mw.partial" / "shards" / "BDOW" / "episodes.json").exists()

    # Rerun: both combinations' shards are reused, no episode is run again.
    monkeypatch.setattr(collect_mod, "consolidate", real_consolidate)
    monkeypatch.setattr(collect_mod, "run_plan", lambda *a, **k: iter(()))
    collect(cfg, out, progress=False)
    assert load_dataset(out).meta["n_episodes"] == 2
    assert not (tmp_path / ".mw.partial").exists()


def test_which_replacement_is_kept_depends_on_the_workers_and_is_part_of_the_datas_identity(tmp_path):
    """Seed 4's DWOB: its 15th planned episode fails, so a second pass plans two replacements, of 492 and
    466 steps. One worker runs them in turn and keeps the first; two workers run one each, and the second
    finishes first and is kept. So `workers` (and `frames_per_batch`, which sets the lockstep) decide the data:
    both are in its meta and in the fingerprint a resumed collection must match. (Seed 4 of the published
    Meta-World results was collected with 1 worker; docs/data.md, "Reproducing the data".)"""
    from wldm.data.collect import episode_seed
    from wldm.envs.tasks import get_suite

    index = get_suite("metaworld").all_combos().index("DWOB")
    first_pass = [episode_seed(4, index, 0, k) for k in range(15)]
    replacements = [episode_seed(4, index, 1, k) for k in range(2)]
    kept = {}
    for workers in (1, 2):
        cfg = CollectConfig(combos=["DWOB"], demos_per_combo=15, workers=workers, seed=4, n_clusters=4,
                            frames_per_batch=10)
        ds = load_dataset(collect(cfg, tmp_path / f"workers{workers}", progress=False))
        assert ds.meta["collection"]["rejected"] == 1 and ds.meta["config"]["workers"] == workers
        assert ds.meta["config"]["frames_per_batch"] == 10
        kept[workers] = (ds.episodes["seed"].tolist(), ds.episodes["length"].tolist()[-1])
    assert kept[1] == (first_pass[:14] + [replacements[0]], 492)
    assert kept[2] == (first_pass[:14] + [replacements[1]], 466)
    assert CollectConfig(workers=1).fingerprint() != CollectConfig(workers=2).fingerprint()
    assert CollectConfig(frames_per_batch=10).fingerprint() != CollectConfig().fingerprint()


def test_pixel_dataset_stores_upright_uint8_frames(tmp_path):
    cfg = CollectConfig(combos=["BWDO"], demos_per_combo=1, workers=1, pixels=True, image_size=32, n_clusters=4)
    ds = load_dataset(collect(cfg, tmp_path / "px", progress=False))
    px = ds.test.episode(0)["pixels"]
    assert px.dtype == torch.uint8 and px.shape[1:] == (3, 32, 32) and px.float().std() > 10
    b = next(iter(ds.test.sampler(4, seed=0, frames="pixels", video_frames=8)))
    assert b["demo", "video"].shape == (4, 8, 3, 32, 32) and b["future", "video"].dtype == torch.uint8
    # a pixel-video WL-DM trains on it (CNN tokenizer for video and future frames)
    from wldm.modules import make_policy
    from wldm.objectives import WLDMLoss

    parts = make_policy("gpt", ds, frames="pixels", image_size=32, hidden=32, layers=1, heads=2, video_frames=8,
                        skill_horizon=10)
    loss = WLDMLoss(parts.encoder, parts.action_head, parts.prior, parts.prior_action_head, parts.skill_head)
    out = loss(b)
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    assert parts.encoder.module.frame_tokenizer.conv[0].weight.grad.abs().sum() > 0
    assert parts.prior.module.frame_tokenizer.conv[0].weight.grad.abs().sum() > 0


def test_bad_collect_config_raises():
    with pytest.raises(ValueError, match="unknown task letter"):
        CollectConfig(combos=["DOBX"]).validate()
    with pytest.raises(ValueError, match="demos_per_combo"):
        CollectConfig(demos_per_combo=0).validate()


def test_wldm_loss_runs_on_real_windows(ds):
    from wldm.modules import make_policy
    from wldm.objectives import WLDMLoss

    parts = make_policy("gpt", ds, hidden=32, layers=2, heads=2, video_frames=16, skill_horizon=6)
    loss = WLDMLoss(parts.encoder, parts.action_head, parts.prior, parts.prior_action_head, parts.skill_head)
    batch = next(iter(ds.train.sampler(8, seed=0, video_frames=16, skill_max=6)))
    out = loss(batch)
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    assert torch.isfinite(total) and out["loss_mi_plus"] > 0 and out["loss_prior_bc"] > 0
