"""The fast training paths compute what the straightforward ones do (issue: speed and scale)."""

import sys
from pathlib import Path

import pytest
import torch

from wldm.data import ActionKMeans, load_dataset
from wldm.modules import make_policy
from wldm.objectives import WLDMLoss

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from plain_wldm import PlainWLDM, plain_inputs  # noqa: E402
from train_speed import synthetic_batch  # noqa: E402

SMALL = dict(hidden=32, layers=2, heads=2, window=20, video_frames=64, future_max=40, skill_horizon=10)


@pytest.fixture
def kmeans():
    torch.manual_seed(0)
    return ActionKMeans(torch.rand(32, 4) * 2 - 1)


def padded_batch(B=12, per_video=3):
    """Windows with padded futures (L ~ U[20, 40]), a left-padded window and a short video."""
    td = synthetic_batch(B, per_video)
    td["mask"][0, :7] = False
    td["observation"][0, :7] = 0
    td["demo", "mask"][: per_video, 50:] = False  # one demonstration with 50 frames
    return td


def wldm(parts):
    return WLDMLoss(parts.encoder, parts.action_head, parts.prior, parts.prior_action_head, parts.skill_head,
                    alpha1=1.0, alpha2=1.0)


def test_plain_reference_computes_the_wldm_loss(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm(parts)
    ref = PlainWLDM(kmeans.centers, hidden=32, layers=2, heads=2)
    ref.load_from_parts(parts.modules().state_dict())
    td = padded_batch()
    torch.manual_seed(0)
    a = loss(td)  # shared videos, packed futures
    torch.manual_seed(0)
    b = ref(*plain_inputs(td), alpha1=1.0, alpha2=1.0)  # every token through every block
    for key in b:
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6, msg=key)


@pytest.mark.parametrize("backbone", ["gpt", "dt", "vima", "vip"])
def test_one_encoding_per_video_gives_the_same_losses_and_gradients(kmeans, backbone):
    parts = make_policy(backbone, kmeans=kmeans, **SMALL)
    loss = wldm(parts)
    td = padded_batch()

    def run(batch):
        loss.zero_grad(set_to_none=True)
        torch.manual_seed(0)
        out = loss(batch)
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        return out, {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}

    shared, g_shared = run(td)
    per_row, g_row = run(td.exclude(("demo", "id")))
    for key in ("loss_bc", "loss_prior_bc", "loss_mi_minus", "loss_mi_plus"):
        torch.testing.assert_close(shared[key], per_row[key], rtol=1e-5, atol=1e-6, msg=key)
    assert g_shared.keys() == g_row.keys()
    for name in g_row:
        torch.testing.assert_close(g_shared[name], g_row[name], rtol=1e-4, atol=1e-6, msg=name)


def test_per_video_sampler_groups_windows_and_visits_every_anchor_once(tmp_path):
    from wldm.data.collect import CollectConfig, collect

    data = load_dataset(collect(CollectConfig(combos=["DOWB", "BODW"], demos_per_combo=2, workers=1, n_clusters=8),
                                tmp_path / "mw", progress=False))
    B = 8  # 4 training demonstrations, 2 groups of 4 windows per batch
    plain = data.train.sampler(B, seed=1)
    grouped = data.train.sampler(B, seed=1, per_video=4)
    g = lambda: torch.Generator().manual_seed(123)  # noqa: E731
    assert torch.equal(plain._order(g()), torch.randperm(plain.n_anchors, generator=g()))  # per_video=1: unchanged
    order = grouped._order(g())
    assert torch.equal(order.sort().values, torch.arange(grouped.n_anchors))
    batches = grouped.n_anchors // B
    episodes = grouped._anchor_episode[order][: batches * B].view(-1, B)
    distinct = torch.tensor([e.unique().numel() for e in episodes])
    assert distinct.max() <= B // 4 + 1, distinct  # a group may straddle two batches
    shuffled = plain._anchor_episode[plain._order(g())][: batches * B].view(-1, B)
    assert torch.tensor([e.unique().numel() for e in shuffled]).float().mean() > distinct.float().mean() + 0.5
    batch = next(grouped.iter_epoch(0))
    assert torch.equal(batch["demo", "id"], batch["meta", "episode"])
    same = batch["demo", "id"][:, None] == batch["demo", "id"][None]
    videos = batch["demo", "video"]
    assert torch.equal(videos[same.nonzero()[:, 0]], videos[same.nonzero()[:, 1]])
