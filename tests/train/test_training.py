"""The training loop: resume, determinism, checkpoints, loggers, precision, every method's config, learning-rate schedules."""

import json
from pathlib import Path

import pytest
import torch

from tiny_runs import METHODS, model_state, small_cfg
from wldm.config import load_config
from wldm.data import load_dataset
from wldm.methods import build
from wldm.train import load_checkpoint, parts_from_checkpoint, train


def test_resume_reaches_the_same_result_as_an_uninterrupted_run(tiny, tmp_path):
    straight = train(small_cfg(tiny, tmp_path / "a", "epochs=2"))
    # killed after the first epoch, then resumed
    train(small_cfg(tiny, tmp_path / "b", "epochs=1"))
    resumed = train(small_cfg(tiny, tmp_path / "b", "epochs=2", "resume=true"))
    # killed in the middle of an epoch (checkpoint at step 3), then resumed
    train(small_cfg(tiny, tmp_path / "c", "epochs=2", "max_steps=3"))
    mid = train(small_cfg(tiny, tmp_path / "c", "epochs=2", "resume=true"))
    a, b, c = model_state(straight), model_state(resumed), model_state(mid)
    assert load_checkpoint(Path(straight) / "last.pt")["step"] == load_checkpoint(Path(mid) / "last.pt")["step"]
    # the training time adds up over the resumed parts (checkpoint and progress.json)
    first = load_checkpoint(Path(mid) / "last.pt")["train_seconds"]
    train(small_cfg(tiny, tmp_path / "c", "epochs=3", "resume=true"))
    both = load_checkpoint(Path(mid) / "last.pt")["train_seconds"]
    assert 0.05 < first < both
    # progress.json is written after the last checkpoint: at or above it, by the checkpoint's saving time
    # (however slow, under load); a count restarted at the resume would be below it by ``first``
    assert json.loads((Path(mid) / "progress.json").read_text())["train_seconds"] >= both - 0.02
    for key in a:
        assert torch.equal(a[key], b[key]), key
        assert torch.equal(a[key], c[key]), key


def test_training_asks_for_its_threads_as_it_goes(tiny, tmp_path):
    before = torch.get_num_threads()
    asked = []

    def threads() -> int:  # one thread at first, two once another job's core falls idle
        asked.append(torch.get_num_threads())
        return 1 if len(asked) < 3 else 2

    try:
        run = train(small_cfg(tiny, tmp_path / "run", "max_steps=6", "log.every=1"), threads=threads)
        assert len(asked) >= 3 and asked[1] == 1  # asked at the start and at the log steps
        assert torch.get_num_threads() == 2
        assert json.loads((Path(run) / "progress.json").read_text())["threads"] == 2
    finally:
        torch.set_num_threads(before)


def test_resume_refuses_a_run_trained_with_another_config(tiny, tmp_path):
    train(small_cfg(tiny, tmp_path / "a", "max_steps=2"))
    before = (tmp_path / "a" / "last.pt").read_bytes()
    with pytest.raises(ValueError, match=r"different config \(lr: checkpoint 0.0003, now 0.001"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=4", "lr=1e-3", "resume=true"))
    with pytest.raises(ValueError, match=r"model: checkpoint"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=4", "model.hidden=16", "resume=true"))
    with pytest.raises(ValueError, match=r"precision: checkpoint 'fp32', now 'bf16'"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=4", "precision=bf16", "resume=true"))
    assert (tmp_path / "a" / "last.pt").read_bytes() == before
    # how long it runs may change
    run = train(small_cfg(tiny, tmp_path / "a", "max_steps=4", "threads=1", "resume=true"))
    assert load_checkpoint(run / "last.pt")["step"] == 4


def test_resume_compares_the_alphas_the_method_trains_with_not_the_suite_defaults_they_came_from(tiny, tmp_path):
    # trained at alpha2 0.5 over the suite default (10); now the suite default is 0.5 and the method reads it
    train(small_cfg(tiny, tmp_path / "a", "max_steps=2", "method.alpha2=0.5"))
    run = train(small_cfg(tiny, tmp_path / "a", "max_steps=3", "ib_alphas.alpha2=0.5", "resume=true"))
    assert load_checkpoint(run / "last.pt")["step"] == 3
    # a suite default the method reads, changed, changes what is trained
    with pytest.raises(ValueError, match=r"method: checkpoint .*'alpha2': 0.5.*now .*'alpha2': 0.2"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=4", "ib_alphas.alpha2=0.2", "resume=true"))


def test_seeded_training_is_deterministic_and_seeds_matter(tiny, tmp_path):
    a = model_state(train(small_cfg(tiny, tmp_path / "a", "max_steps=4")))
    b = model_state(train(small_cfg(tiny, tmp_path / "b", "max_steps=4")))
    c = model_state(train(small_cfg(tiny, tmp_path / "c", "max_steps=4", "seed=1")))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_checkpoint_holds_state_dicts_config_seed_hash_and_version(tiny, tmp_path):
    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=2"))
    path = Path(run) / "last.pt"
    torch.load(path, weights_only=True)  # tensors and plain Python only, no pickled modules
    state = load_checkpoint(path)
    assert state["dataset_hash"] == load_dataset(tiny).hash
    assert state["seed"] == 0 and state["method"] == "wldm" and state["wldm_version"]
    assert state["config"]["method"]["backbone"] == "gpt"
    assert (Path(run) / "logs").is_dir() and any((Path(run) / "logs").rglob("loss_bc.csv"))
    assert not list(Path(run).glob(".*.tmp"))
    parts = parts_from_checkpoint(state)
    assert parts.config.hidden == 32


def test_tensorboard_logs_the_same_scalars_as_the_csv_logger(tiny, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = Path(train(small_cfg(tiny, tmp_path / "r", "max_steps=4", "log.every=2", "log.tensorboard=true")))
    events = EventAccumulator(str(next((run / "tb").rglob("events.out.tfevents.*")).parent))
    events.Reload()
    logged = {(e.step, round(e.value, 4)) for e in events.Scalars("train/loss_bc")}
    csv = next((run / "logs").rglob("loss_bc.csv")).read_text().split()
    assert len(logged) >= 2 and logged == {(int(line.split(",")[0]), round(float(line.split(",")[1]), 4))
                                           for line in csv}


def test_bf16_mixed_precision_trains_float32_weights_close_to_float32_training(tiny, tmp_path):
    with pytest.raises(ValueError, match=r"precision must be one of \['bf16', 'fp32'\], got 'fp16'"):
        train(small_cfg(tiny, tmp_path / "bad", "max_steps=1", "precision=fp16"))
    assert not (tmp_path / "bad").exists()
    full = load_checkpoint(train(small_cfg(tiny, tmp_path / "a", "max_steps=3")) / "last.pt")
    mixed = load_checkpoint(train(small_cfg(tiny, tmp_path / "b", "max_steps=3", "precision=bf16")) / "last.pt")
    assert mixed["config"]["precision"] == "bf16"
    differs = 0
    for key, value in full["model"].items():
        assert mixed["model"][key].dtype == value.dtype, key
        torch.testing.assert_close(mixed["model"][key], value, rtol=0.05, atol=0.01, msg=key)
        differs += not torch.equal(mixed["model"][key], value)
    assert differs  # bf16 really ran
    # the first step's loss and gradients under autocast are the float32 ones up to bf16 rounding
    cfg = small_cfg(tiny, tmp_path / "unused", "model.dropout=0.0")
    data = load_dataset(tiny)
    batch = next(iter(data.train.sampler(32, seed=0, window=20, video_frames=16, future_max=24, skill_max=4)))
    parts, loss = build(cfg, data)
    loss.set_epoch(1)  # alpha1 on: every term

    def first_step(dtype):
        torch.manual_seed(0)  # the same reparameterisation noise
        loss.zero_grad()
        with torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
            out = loss(batch)
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        total.backward()
        return total.detach(), torch.cat([p.grad.flatten() for p in loss.parameters() if p.grad is not None])

    (l32, g32), (l16, g16) = first_step(None), first_step(torch.bfloat16)
    assert l16 != l32 and abs(l16 / l32 - 1) < 0.02
    assert torch.nn.functional.cosine_similarity(g16, g32, dim=0) > 0.99 and abs(g16.norm() / g32.norm() - 1) < 0.05


def test_a_checkpoint_from_before_precision_kl_reduction_and_lr_schedule_existed_resumes_as_their_old_values(
        tiny, tmp_path):
    train(small_cfg(tiny, tmp_path / "a", "max_steps=2"))
    state = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    del state["config"]["precision"], state["config"]["method"]["kl_reduction"], state["config"]["lr_schedule"]
    torch.save(state, tmp_path / "a" / "last.pt")
    with pytest.raises(ValueError, match=r"method: checkpoint .*'kl_reduction': 'sum'.*now .*'kl_reduction': 'mean'"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=3", "method.kl_reduction=mean", "resume=true"))
    with pytest.raises(ValueError, match=r"lr_schedule: checkpoint 'constant', now 'cosine'"):
        train(small_cfg(tiny, tmp_path / "a", "max_steps=3", "lr_schedule=cosine", "resume=true"))
    run = train(small_cfg(tiny, tmp_path / "a", "max_steps=3", "resume=true"))
    assert load_checkpoint(run / "last.pt")["step"] == 3


@pytest.mark.parametrize("method", METHODS)
def test_every_method_config_composes_and_trains_a_step(tiny, method):
    cfg = load_config("train", ["experiment=mw", f"method={method}", "model.hidden=32", "model.layers=1", "model.heads=2",
                                "windows.video_frames=16", "windows.skill_max=4"])
    assert cfg.method.name == method and cfg.epochs == 30
    data = load_dataset(tiny)
    parts, loss = build(cfg, data)
    batch = next(iter(data.train.sampler(8, seed=0, video_frames=16, skill_max=4)))
    out = loss(batch)
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    assert torch.isfinite(total)
    expected = {"wldm_no_mi_plus": ("loss_mi_plus", 0.0), "wldm_no_mi_minus": ("loss_mi_minus", 0.0)}
    if method in expected:
        key, value = expected[method]
        assert out[key].item() == value


@pytest.mark.parametrize("suite", ["mw", "kitchen"])
def test_every_method_trains_with_cbets_decoder_dropout_and_no_weight_decay(tiny, suite):
    for method in METHODS:
        cfg = load_config("train", [f"experiment={suite}", f"method={method}"])
        # C-BeT's offset weight, but for a trunk that reads past actions on Meta-World (configs/experiment/mw.yaml)
        reads_actions = suite == "mw" and method in ("vdt", "wldm_vdt")
        assert cfg.method.offset_loss_scale == (100.0 if reads_actions else 1000.0), method
        assert cfg.method.focal_gamma == 2.0, method
        assert cfg.weight_decay == 0.0, method
        # Kitchen's measured departures (configs/experiment/kitchen.yaml); Meta-World keeps C-BeT's and the paper's
        assert (cfg.model.dropout, cfg.lr) == ((0.1, 3.0e-4) if suite == "mw" else (0.0, 1.0e-3)), method
        assert (cfg.model.hidden, cfg.model.layers, cfg.model.heads) == ((120, 6, 6) if suite == "mw" else (60, 3, 3))
    cfg = load_config("train", ["experiment=mw", "method=vbet", f"dataset={tiny}", "model.hidden=32", "model.layers=1",
                                "model.heads=2", "method.offset_loss_scale=500"])
    data = load_dataset(tiny)
    parts, loss = build(cfg, data)
    assert loss.offset_loss_scale == 500.0 and loss.focal_gamma == 2.0
    drops = {m.p for m in parts.encoder.modules() if isinstance(m, torch.nn.Dropout)}
    assert drops == {0.1} and all(b.attn.dropout == 0.1 for b in parts.encoder.module.trunk.blocks)
    batch = next(iter(data.train.sampler(8, seed=0, window=20, video_frames=16, future_max=24, skill_max=4)))
    torch.manual_seed(0)
    loss.train()
    assert loss(batch)["loss_bc"] != loss(batch)["loss_bc"]  # dropout draws anew at every step of training
    policy = parts.policy()  # ... and is off when the policy acts
    assert not policy.training and not parts.encoder.module.training
    td = batch[:, ].select("observation", ("demo", "video"), ("demo", "mask"))
    td["observation"] = td["observation"][:, -1]
    first = policy(td.clone())["action"]
    policy.reset()
    assert torch.equal(first, policy(td.clone())["action"])


def test_standardised_observations_come_from_the_training_split_and_travel_with_the_checkpoint(tiny, tmp_path):
    run = train(small_cfg(tiny, tmp_path / "std", "max_steps=2", "model.standardise_obs=true"))
    state = load_checkpoint(Path(run) / "last.pt")
    data = load_dataset(tiny)
    mean, std = data.train.observation_statistics()
    index = torch.cat([torch.arange(s, s + n) for s, n in zip(data.train.episodes["start"].tolist(),
                                                              data.train.episodes["length"].tolist())])
    train_obs = data.steps["observation"][index]
    torch.testing.assert_close(mean, train_obs.mean(0))
    assert not torch.allclose(mean, data.steps["observation"].float().mean(0))  # the test split is left out
    for name in ("encoder.module.obs_tokenizer", "encoder.module.frame_tokenizer", "prior.module.obs_tokenizer"):
        assert torch.equal(state["model"][f"{name}.mean"], mean)
        assert torch.equal(state["model"][f"{name}.std"], std.clamp_min(1e-3))
    parts = parts_from_checkpoint(state)  # rebuilt without the dataset: the statistics come with the weights
    assert state["policy_config"]["standardise_obs"] is True
    assert torch.equal(parts.encoder.module.obs_tokenizer.mean, mean)


def test_lr_factor_is_constant_or_a_cosine_to_zero_and_refuses_other_names():
    from wldm.lr_schedule import lr_factor

    assert [lr_factor("constant", t, 10) for t in (0, 5, 10)] == [1.0, 1.0, 1.0]
    assert [lr_factor("cosine", t, 10) for t in (0, 5, 10)] == pytest.approx([1.0, 0.5, 0.0])
    with pytest.raises(ValueError, match=r"lr_schedule must be one of \['constant', 'cosine'\], got 'linear'"):
        lr_factor("linear", 0, 10)


def test_a_cosine_run_anneals_its_learning_rate_over_its_epochs_and_resumes_on_the_same_curve(tiny, tmp_path):
    def logged_lr(run) -> dict[int, float]:
        rows = next((Path(run) / "logs").rglob("train/lr.csv")).read_text().split()
        return {int(step): float(lr) for step, lr in (row.split(",") for row in rows)}

    straight = train(small_cfg(tiny, tmp_path / "a", "epochs=2", "lr_schedule=cosine", "log.every=1"))
    lr = logged_lr(straight)
    steps = load_checkpoint(Path(straight) / "last.pt")["step"]
    assert lr[1] == pytest.approx(3e-4) and lr[steps] < 3e-4 * 0.05
    assert all(lr[t + 1] < lr[t] for t in range(1, steps))
    constant = train(small_cfg(tiny, tmp_path / "k", "epochs=2", "log.every=1"))
    assert set(logged_lr(constant).values()) == {3e-4}
    assert not all(torch.equal(a, b) for a, b in zip(model_state(straight).values(), model_state(constant).values()))
    # killed in the middle (max_steps stops it on the curve of its 2 epochs), then resumed
    train(small_cfg(tiny, tmp_path / "b", "epochs=2", "lr_schedule=cosine", "max_steps=3"))
    resumed = train(small_cfg(tiny, tmp_path / "b", "epochs=2", "lr_schedule=cosine", "resume=true"))
    for key, value in model_state(straight).items():
        assert torch.equal(value, model_state(resumed)[key]), key
    # its epochs fix its curve: resumed for 3, its remaining steps would follow another one
    before = (Path(resumed) / "last.pt").read_bytes()
    with pytest.raises(ValueError, match=r"different config \(epochs: checkpoint 2, now 3\)"):
        train(small_cfg(tiny, tmp_path / "b", "epochs=3", "lr_schedule=cosine", "resume=true"))
    assert (Path(resumed) / "last.pt").read_bytes() == before
    # at a constant rate a run may train on for more epochs
    longer = train(small_cfg(tiny, tmp_path / "k", "epochs=3", "log.every=1", "resume=true"))
    assert load_checkpoint(Path(longer) / "last.pt")["step"] == steps * 3 // 2
    with pytest.raises(ValueError, match="lr_schedule must be one of"):
        train(small_cfg(tiny, tmp_path / "bad", "lr_schedule=step"))
    assert not (tmp_path / "bad").exists()
