"""Training loop, checkpoints, resume, method configs, evaluation."""

import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from wldm.config import load_config
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.envs.metaworld_expert import MetaWorldExpertPolicy
from wldm.eval import evaluate
from wldm.eval.evaluate import EvalReport
from wldm.methods import build
from wldm.train import load_checkpoint, parts_from_checkpoint, train

METHODS = ["wldm", "vbet", "vdt", "vima", "vip", "wldm_no_mi_plus", "wldm_no_mi_minus", "wldm_state_prior",
           "wldm_vdt", "wldm_vima"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "mw"
    cfg = CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8)
    return collect(cfg, out, progress=False)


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


def test_rows_sharing_cores_take_the_threads_of_the_rows_not_running(monkeypatch):
    import multiprocessing as mp

    import wldm.reproduce.pool as rp

    active = mp.get_context("spawn").Value("i", 2)
    monkeypatch.setattr(rp, "_active_rows", active)
    monkeypatch.setattr(rp, "_cores", 4)
    assert rp.shared_threads() == 2
    active.value = 1
    assert rp.shared_threads() == 4  # the other row is done and no row is queued: its cores join
    active.value = 5
    assert rp.shared_threads() == 1
    active.value = 0
    assert rp.shared_threads() == 4


def _wait_for(condition, what: str, seconds: float = 120.0) -> None:
    import time

    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {seconds:.0f} s for {what}")
        time.sleep(0.01)


def _probe_row(label: str, done: str) -> tuple[int, int]:
    """A table row in a reproduce worker that reports ``(active rows, its threads)``: ``first`` while both rows
    run, ``second`` once ``first`` has ended (each waits for its moment, so no timing decides the outcome)."""
    import wldm.reproduce.pool as rp

    if label == "first":
        _wait_for(lambda: rp.active_rows() == 2, "both rows to start")
        seen = rp.active_rows(), rp.shared_threads()
        Path(done).write_text("")
        return seen
    _wait_for(lambda: Path(done).exists() and rp.active_rows() == 1, "the first row to end")
    return rp.active_rows(), rp.shared_threads()


def test_reproduce_workers_count_their_rows_and_a_row_left_alone_takes_the_idle_cores(tmp_path):
    from functools import partial

    from wldm.reproduce import CommandClock, run_rows

    row = partial(_probe_row, done=str(tmp_path / "first-done"))
    entries = [("first",), ("second",)]
    seen = run_rows(row, entries, jobs=2, runs=tmp_path, started=0.0, status_every=0,
                     clock=CommandClock(tmp_path / "table"), share_cores=4)
    assert seen == [(2, 2), (1, 4)]
    # without sharing, workers count nothing and rows keep their threads
    assert run_rows(_active_rows_seen, [(), ()], jobs=2, runs=tmp_path, started=0.0, status_every=0,
                     clock=CommandClock(tmp_path / "table")) == [0, 0]


def _row_that_fails_or_waits(label: str, flag: str) -> str:
    import wldm.reproduce.pool as rp

    started = Path(flag, "slow started")
    if label == "bad":  # fails once "slow" runs, however long its worker took to unpickle and start it
        deadline = time.monotonic() + 120
        while not started.exists():
            assert time.monotonic() < deadline, "the slow row never started"
            time.sleep(0.05)
        raise ValueError("bad row's config")
    if label == "slow":
        # held until "bad" has failed; then each queued row is taken after the stop was set, by this worker
        # or by the one that failed
        started.write_text("")
        assert rp._stop.wait(timeout=120), "the failed row never set the stop event"
    Path(flag, label).write_text("")
    return label


def test_a_failed_row_is_reported_at_once_and_the_running_rows_finish_first(tmp_path, capfd):
    from functools import partial

    from wldm.reproduce import CommandClock, run_rows

    row = partial(_row_that_fails_or_waits, flag=str(tmp_path))
    entries = [("slow",), ("bad",), ("queued 1",), ("queued 2",), ("queued 3",)]
    with pytest.raises(ValueError, match="bad row's config"):
        run_rows(row, entries, jobs=2, runs=tmp_path, started=0.0, status_every=0,
                 clock=CommandClock(tmp_path / "table"))
    err = capfd.readouterr().err
    assert "row 'bad' failed; no queued row starts" in err and "bad row's config" in err
    assert (tmp_path / "slow").exists()  # the running row was not killed
    # none of the queued rows started, though the pool had handed some to its workers before "bad" failed
    assert not any((tmp_path / f"queued {i}").exists() for i in (1, 2, 3))


def _active_rows_seen() -> int:
    import wldm.reproduce.pool as rp

    return rp.active_rows()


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


def test_evaluation_of_the_expert_scores_full_success_and_is_repeatable(tiny):
    data = load_dataset(tiny)
    kwargs = dict(combos=["ODWB", "DOWB"], videos_per_combo=1, runs_per_video=2, progress=False, label="expert")
    report = evaluate(MetaWorldExpertPolicy(seed=0), data, **kwargs)
    assert len(report.episodes) == 4
    assert report.per_combo()["ODWB"]["ordered"] == 4.0 and report.summary()["ordered_mean"] == 4.0
    assert [e["completed"] for e in report.episodes] == ["ODWB", "ODWB", "DOWB", "DOWB"]
    again = evaluate(MetaWorldExpertPolicy(seed=0), suite="metaworld", dataset=str(tiny), **kwargs)
    assert again.episodes == report.episodes
    # each episode is fixed by its seed and video: sharing a combination's plan over 2 env slots changes nothing
    shared = evaluate(MetaWorldExpertPolicy(seed=0), data, envs_per_combo=2, **kwargs)
    assert shared.episodes == report.episodes
    with pytest.raises(ValueError, match=r"envs_per_combo must be in \[1, videos x runs = 2\]"):
        evaluate(MetaWorldExpertPolicy(seed=0), data, envs_per_combo=3, **kwargs)
    assert "| expert (ordered) | 4.00 | 4.00 | 4.00 ± 0.00 |" in report.markdown()


def test_evaluating_a_checkpoint_writes_table_csv_and_json(tiny, tmp_path):
    from wldm.eval.run import evaluate_checkpoint

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=2"))
    base = [f"checkpoint={run}/last.pt", "combos=[ODWB]", "videos_per_combo=1", "runs_per_video=2",
            "max_episode_steps=40", "progress=false"]
    cfg = load_config("eval", base)
    report = evaluate_checkpoint(cfg)
    again = evaluate_checkpoint(load_config("eval", [*base, "overwrite=true"]))  # (refused without: it is there)
    assert report.episodes == again.episodes and len(report.episodes) == 2
    assert all(e["steps"] == 40 for e in report.episodes)
    # each collector batch's arrival time, in order, within the whole evaluation's time
    arrivals = report.batch_seconds
    assert len(arrivals) >= 1 and arrivals == sorted(arrivals) and 0 < arrivals[-1] <= report.seconds
    out = Path(run) / "eval"
    assert {p.name for p in out.iterdir()} >= {"results.json", "episodes.csv", "table.md"}
    saved = json.loads((out / "results.json").read_text())
    assert len(saved["batch_seconds"]) == len(arrivals)
    # what made it: the checkpoint by its SHA-256, its training config, the dataset, the protocol, the code
    import wldm
    from wldm.data.storage import file_sha256
    from wldm.provenance import git_commit

    made = saved["provenance"]
    data = load_dataset(str(tiny))
    assert made["checkpoint_sha256"] == file_sha256(Path(run) / "last.pt")
    assert made["dataset_hash"] == made["trained_dataset_hash"] == data.hash
    assert made["train_config"] == load_checkpoint(Path(run) / "last.pt")["config"] and made["seed"] == 0
    window = made["train_config"]["windows"]["window"]
    # a table row's keys (the training window's history is every row's, so it is left out)
    assert made["protocol"] == {"suite": "metaworld", "combos": ["ODWB"], "videos_per_combo": 1, "runs_per_video": 2,
                                "max_episode_steps": 40, "frames": "state",
                                "video_frames": parts_from_checkpoint(load_checkpoint(Path(run) / "last.pt")).config.video_frames,
                                "seed": 0, "label": "wldm", "workers": 1, "envs_per_combo": None, "bins": "argmax"}
    assert made["version"] == wldm.__version__ and made["commit"] == git_commit() != "unknown"
    assert "torch" in made["machine"] and made["date"][:4].isdigit()
    assert EvalReport.load(out).provenance == made
    # a shorter history when acting, recorded with the protocol; out of range, refused by name
    short = evaluate_checkpoint(load_config("eval", [*base, "history=2", f"out_dir={tmp_path / 'h2'}"]))
    assert short.provenance["protocol"]["history"] == 2 and len(short.episodes) == 2
    with pytest.raises(ValueError, match=f"history must be a number of observations from 1 to the training window {window}"):
        evaluate_checkpoint(load_config("eval", [*base, f"history={window + 1}", f"out_dir={tmp_path / 'h9'}"]))
    assert not (tmp_path / "h9").exists()


def test_a_run_whose_decoders_read_the_state_trains_saves_and_evaluates(tiny, tmp_path):
    """``model.decoder_state=true``: the checkpoint rebuilds decoders that read the state token (the first layer
    of the action decoder takes h_v and the token), and its policy acts through them in a collector."""
    from wldm.eval.run import evaluate_checkpoint

    runs = {flag: train(small_cfg(tiny, tmp_path / flag, "max_steps=2", f"model.decoder_state={flag}"))
            for flag in ("true", "false")}
    parts = parts_from_checkpoint(load_checkpoint(Path(runs["true"]) / "last.pt"))
    assert parts.config.decoder_state and parts.action_head.state_dim == parts.skill_head.state_dim == 32
    assert parts.prior_action_head.state_dim == 32
    assert parts_from_checkpoint(load_checkpoint(Path(runs["false"]) / "last.pt")).action_head.state_dim == 0
    first_layer = {}
    for flag, run in runs.items():
        report = evaluate_checkpoint(load_config("eval", [f"checkpoint={run}/last.pt", "combos=[ODWB]", "videos_per_combo=1",
                                                          "runs_per_video=1", "max_episode_steps=10", "progress=false"]))
        assert len(report.episodes) == 1
        first_layer[flag] = parts_from_checkpoint(load_checkpoint(Path(run) / "last.pt")).action_head.mlp[0].weight.shape
    assert first_layer == {"true": (64, 32 + 32), "false": (64, 32)}


def test_a_policy_told_the_task_order_by_task_frames_trains_saves_and_evaluates(tiny, tmp_path):
    """``frames=task`` (WL-DM): the video tokenizers read one-hots of the suite's tasks (never standardised, while the
    observations are), the checkpoint rebuilds it, and the policy acts on the task frames the evaluation
    makes of its demonstration videos."""
    from wldm.eval.run import evaluate_checkpoint

    run = train(small_cfg(tiny, tmp_path / "task", "max_steps=2", "frames=task", "model.standardise_obs=true"))
    parts = parts_from_checkpoint(load_checkpoint(Path(run) / "last.pt"))
    assert parts.config.frames == "task"
    for encoder in (parts.encoder.module, parts.prior.module):  # the prior reads the future segment's frames
        assert encoder.frame_tokenizer.in_dim == 4 and not encoder.frame_tokenizer.standardise
        assert encoder.obs_tokenizer.standardise
    report = evaluate_checkpoint(load_config("eval", [f"checkpoint={run}/last.pt", "combos=[ODWB]", "videos_per_combo=1",
                                                      "runs_per_video=1", "max_episode_steps=10", "progress=false"]))
    assert len(report.episodes) == 1


def test_eval_diagnostics_write_the_probes_the_video_dependence_and_the_bottleneck_noise(tmp_path):
    """``wldm eval diagnostics=true`` on a held-out split of two first tasks (ODWB, DOBW) writes every
    diagnostic, each over the held-out demonstrations."""
    from wldm.eval.run import evaluate_checkpoint

    data = collect(CollectConfig(combos=["DOWB", "ODWB", "DOBW"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    run = train(small_cfg(data, tmp_path / "r", "max_steps=2"))
    evaluate_checkpoint(load_config("eval", [f"checkpoint={run}/last.pt", "combos=[ODWB]", "videos_per_combo=1",
                                             "runs_per_video=1", "max_episode_steps=5", "progress=false",
                                             "diagnostics=true", f"out_dir={tmp_path / 'eval'}"]))
    out = tmp_path / "eval"
    assert {"hv_diagnostics.json", "hv_pca.png", "video_dependence.json", "bottleneck_noise.json"} <= {p.name for p in out.iterdir()}
    assert set(json.loads((out / "video_dependence.json").read_text())) == {"O", "D"}
    noise = json.loads((out / "bottleneck_noise.json").read_text())
    assert set(noise) == {"0", "20", "40"} and all(v["demos"] == 2 and v["scale"] > 0 for v in noise.values())


def test_a_checkpoint_that_would_run_code_when_loaded_is_refused_unread(tiny, tmp_path):
    marker = tmp_path / "code-ran"

    class Payload:
        def __reduce__(self):  # unpickling would call open(marker, "w"), creating the file
            return (open, (str(marker), "w"))

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=1"))
    state = torch.load(run / "last.pt", weights_only=True)
    torch.save(state | {"payload": Payload()}, tmp_path / "forged.pt")
    with pytest.raises(ValueError, match="holds more than tensors and plain Python"):
        load_checkpoint(tmp_path / "forged.pt")
    assert not marker.exists()
    assert load_checkpoint(run / "last.pt")["step"] == 1  # the real one loads


def test_evaluating_on_another_dataset_than_the_checkpoints_is_refused_by_name(tiny, tmp_path):
    from wldm.eval.run import evaluate_checkpoint

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=1"))
    other = collect(CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8, seed=1),
                    tmp_path / "other", progress=False)
    base = [f"checkpoint={run}/last.pt", f"dataset={other}", "combos=[ODWB]", "videos_per_combo=1", "runs_per_video=1",
            "max_episode_steps=10", "progress=false", f"out_dir={tmp_path / 'eval'}"]
    trained, held = load_dataset(tiny).hash[:12], load_dataset(other).hash[:12]
    with pytest.raises(ValueError, match=rf"trained on {tiny} \(suite 'metaworld', hash {trained}\), not on {other} "
                                         rf"\(suite 'metaworld', hash {held}\)"):
        evaluate_checkpoint(load_config("eval", base))
    assert not (tmp_path / "eval").exists()
    report = evaluate_checkpoint(load_config("eval", base + ["allow_other_dataset=true"]))
    assert len(report.episodes) == 1


def test_evaluation_logs_scalars_to_csv_and_table_and_videos_to_offline_wandb(tiny, tmp_path):
    from wldm.eval.run import evaluate_checkpoint

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=2"))
    out = tmp_path / "eval"
    # ODWB is held out, DOWB a training combination: both get rollout videos
    cfg = load_config("eval", [f"checkpoint={run}/last.pt", "combos=[ODWB, DOWB]", "videos_per_combo=1",
                               "runs_per_video=1", "max_episode_steps=30", "progress=false", "record_videos=2",
                               "video_size=48", "log.wandb=true", f"out_dir={out}"])
    report = evaluate_checkpoint(cfg)
    assert (out / "videos" / "DOWB.gif").exists()
    csv = next(out.glob("logs/*/scalars/eval/ordered_mean.csv")).read_text().strip()
    assert float(csv.split(",")[1]) == report.summary()["ordered_mean"]
    assert next(out.glob("logs/*/scalars/eval/ODWB/set.csv"))
    assert (out / "videos" / "ODWB.gif").exists()
    media = [p.name for p in out.rglob("*.gif") if "wandb" in p.parts]
    assert media and any(p.name.endswith(".table.json") for p in out.rglob("*.json") if "wandb" in p.parts)


def test_reproduce_trains_evaluates_and_tabulates_each_row(tiny, tmp_path):
    from wldm.reproduce import reproduce

    from omegaconf import OmegaConf

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                       "eval.combos=[ODWB]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.tiny = ["wldm", {"label": "no MI+", "method": "wldm_no_mi_plus", "overrides": ["method.alpha2=0.0"]}]
    cfg.validation.enabled = True
    cfg.validation.videos_per_combo, cfg.validation.runs_per_video = 1, 2  # the tiny dataset: 1 demo per combination
    table = reproduce("tiny", cfg, quick=True)
    text = table.read_text()
    assert "| wldm (ordered) |" in text and "| no MI+ (ordered) |" in text
    assert (tmp_path / "runs" / "mw-quick" / "no_MI+" / "eval-sampled" / "results.json").exists()
    # test-free model selection: the same policies on the training combinations (DOWB, BODW)
    assert "Training combinations (test-free model selection; 1 videos x 2 runs" in text
    assert re.search(r"\| no MI\+ \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \|", text)
    import json

    check = json.loads((tmp_path / "runs" / "mw-quick" / "wldm" / "eval-train-sampled" / "results.json").read_text())
    assert sorted(check["combos"]) == ["BODW", "DOWB"]


def test_rollout_video_shows_demo_beside_policy(tiny, tmp_path):
    import imageio.v2 as imageio

    from wldm.eval.video import demo_frames, record_rollout, side_by_side

    data = load_dataset(tiny)
    frames = demo_frames(data.test, 0, size=48)
    assert frames.shape[1:] == (48, 48, 3) and len(frames) == int(data.test.episodes["length"][0])
    ro = record_rollout(MetaWorldExpertPolicy(seed=0), data.test, 0, size=48, video_frames=16)
    assert ro["success_count"][-1] == 4 and ro["frames"].shape[1:] == (48, 48, 3)
    path = side_by_side(frames, ro["frames"], ro["success_count"], ro["combo"], tmp_path / "v.gif", stride=20)
    gif = imageio.mimread(path)
    assert len(gif) == -(-len(ro["frames"]) // 20) and gif[0].shape[:2] == (48, 96)


def test_hv_diagnostics_probe_and_plot(tiny, tmp_path):
    from wldm.eval.diagnostics import hv_diagnostics, probe

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=2"))
    parts = parts_from_checkpoint(load_checkpoint(Path(run) / "last.pt"))
    data = load_dataset(tiny)
    result = hv_diagnostics(parts, data, tmp_path / "diag")
    assert set(result) == {"current", "next", "previous"}
    assert {"accuracy", "state_only_accuracy", "fit_on_train_accuracy", "state_fit_on_train_accuracy"} <= set(
        result["current"])
    assert (tmp_path / "diag" / "hv_pca.png").stat().st_size > 1000
    # a probe reads a label that h_v encodes perfectly
    rng = np.random.default_rng(0)

    def encoded(code: np.ndarray) -> dict:
        labels = rng.integers(0, 4, 400)
        return {"h": code[labels] + 0.01 * rng.normal(size=(400, 4)), "current": labels,
                "episode": np.repeat(np.arange(8), 50)}

    reps = encoded(np.eye(4))
    assert probe(reps, "current")["accuracy"] == 1.0
    # fitted on other demonstrations: found where they encode it, not where they encode another label
    assert probe(reps, "current", fit=encoded(np.eye(4)))["accuracy"] == 1.0
    assert probe(reps, "current", fit=encoded(np.eye(4)[[1, 2, 3, 0]]))["accuracy"] == 0.0
    # per true class: a new demonstration that encodes only class 3 as the fitted ones encode class 0
    one_short = probe(encoded(np.eye(4)[[0, 1, 2, 0]]), "current", fit=encoded(np.eye(4)))
    assert one_short["per_class"] == {0: 1.0, 1: 1.0, 2: 1.0, 3: 0.0}
    assert one_short["read_as"][3] == {0: 1.0} and one_short["read_as"][1] == {1: 1.0}  # its misses read as class 0


def test_probed_demonstrations_are_spread_over_the_splits_orders():
    from types import SimpleNamespace

    from wldm.eval.diagnostics import spread_demos

    # stored order by order, as a collected split is
    split = SimpleNamespace(episodes={"tasks": torch.tensor([[0, 1]] * 3 + [[1, 0]] * 2 + [[2, 0]] * 1)})
    assert spread_demos(split, 4) == [0, 3, 5, 1]
    assert sorted(spread_demos(split)) == list(range(6))


def test_video_dependence_tells_a_policy_that_reads_its_video_from_one_that_cannot(tiny):
    """make run's committed V-BET acts on its video from the first step (all episodes start from one pose);
    the same weights with the video tokens left out cannot, and the measure says so."""
    import copy

    from wldm.eval.diagnostics import video_dependence
    from wldm.quickstart import PRETRAINED_DIR

    parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    train = load_dataset(tiny).train  # DOWB and BODW: two first tasks
    seen = video_dependence(parts, train, steps=(0, 30))
    assert set(seen) == {"D", "B"} and all(v[t]["demos"] == 1 for v in seen.values() for t in (0, 30))
    assert all(task[0]["change"] > 1e-2 for task in seen.values()), seen
    assert seen["D"][0]["own_mse"] < seen["D"][0]["swapped_mse"]  # shown DOWB, it starts on the drawer
    blind = copy.deepcopy(parts)
    blind.encoder.module.sees_video = False
    for task in video_dependence(blind, train, steps=(0, 30)).values():
        assert task[0]["change"] == task[30]["change"] == 0.0 and task[0]["own_mse"] == task[0]["swapped_mse"]


def test_opening_error_is_the_own_video_error_of_each_orders_demonstrations(tiny):
    """Per order, the mean over steps of what video_dependence measures per first task (the tiny split's two
    orders start with different tasks); without the video tokens the errors change."""
    import copy

    from wldm.eval.diagnostics import opening_error, video_dependence
    from wldm.quickstart import PRETRAINED_DIR

    parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    train = load_dataset(tiny).train  # DOWB and BODW
    opening = opening_error(parts, train, steps=(0, 30))
    seen = video_dependence(parts, train, steps=(0, 30))
    assert set(opening) == {"DOWB", "BODW"} and all(v["demos"] == 1 for v in opening.values())
    assert all(v["scale"] == 0 and v["mse_sampled"] == v["mse"] for v in opening.values())  # V-BET: deterministic
    wldm = opening_error(parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "wldm.pt")), train, steps=(0, 30))
    assert all(v["scale"] > 1e-3 and v["mse_sampled"] != v["mse"] for v in wldm.values()), wldm
    for order, first in (("DOWB", "D"), ("BODW", "B")):
        assert opening[order]["mse"] == pytest.approx((seen[first][0]["own_mse"] + seen[first][30]["own_mse"]) / 2)
    blind = copy.deepcopy(parts)
    blind.encoder.module.sees_video = False
    assert opening_error(blind, train, steps=(0, 30)) != opening

    # a head sure of one bin k: both bin measures are the share of the labels whose k-means bin is k
    sure = copy.deepcopy(parts)
    last = sure.action_head.mlp[-1]
    K = sure.action_head.n_bins
    labels = {order: torch.stack([train.episode(e)["action"][t] for t in (0, 30)])  # [2, A]
              for order, e in (("DOWB", 0), ("BODW", 1))}
    assert train.episodes["tasks"].tolist() == [[0, 1, 3, 2], [2, 1, 0, 3]]  # DOWB, BODW (letters DOBW)
    k = int(sure.action_head.kmeans(labels["DOWB"][:1])[0])
    with torch.no_grad():
        last.weight[:K].zero_()
        last.bias[:K] = -50.0
        last.bias[k] = 50.0
    measured = opening_error(sure, train, steps=(0, 30))
    for order, label in labels.items():
        share = float((sure.action_head.kmeans(label)[0] == k).float().mean())
        assert measured[order]["bin_probability"] == pytest.approx(share, abs=1e-6)
        assert measured[order]["bin_accuracy"] == share
    assert measured["DOWB"]["bin_accuracy"] > 0
    assert 0 < opening["DOWB"]["bin_probability"] < 1 and opening["DOWB"]["bin_probability"] != measured["DOWB"]["bin_probability"]


def test_bottleneck_noise_separates_the_noise_from_what_the_video_says(tiny):
    """make run's committed WL-DM trains its head under noise, V-BET has none; the first tasks' distance
    is small for a policy that cannot see its video, and a split of one first task is refused."""
    import copy

    from wldm.eval.diagnostics import bottleneck_noise
    from wldm.quickstart import PRETRAINED_DIR

    train = load_dataset(tiny).train  # DOWB and BODW: one demonstration per first task
    wldm = bottleneck_noise(parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "wldm.pt")), train, steps=(0, 30))
    vbet_parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    vbet = bottleneck_noise(vbet_parts, train, steps=(0, 30))
    for t in (0, 30):
        assert wldm[t]["demos"] == vbet[t]["demos"] == 2
        assert wldm[t]["scale"] > 1e-3 and wldm[t]["mse_sampled"] != wldm[t]["mse_mean"], wldm
        assert vbet[t]["scale"] == 0.0 and vbet[t]["mse_sampled"] == vbet[t]["mse_mean"], vbet
        assert wldm[t]["within"] == vbet[t]["within"] == 0.0  # one demonstration per first task
        assert wldm[t]["between"] > 1e-2 and vbet[t]["between"] > 1e-2
    blind = copy.deepcopy(vbet_parts)
    blind.encoder.module.sees_video = False
    # the arm starts from one pose and the objects nearly so: without the video the first tasks barely differ
    assert bottleneck_noise(blind, train, steps=(0,))[0]["between"] < 0.25 * vbet[0]["between"]
    one_first_task = copy.copy(train)
    one_first_task.episodes = train.episodes[:1]
    with pytest.raises(ValueError, match="at least two first tasks"):
        bottleneck_noise(vbet_parts, one_first_task)


def is_subsequence(part: str, whole: str) -> bool:
    letters = iter(whole)
    return all(c in letters for c in part)


def test_evaluation_agrees_across_env_backends_and_two_worker_processes(tiny, tmp_path):
    """A policy that completes tasks (make run's committed V-BET), so that episodes differ: the same
    episodes from the batched, serial and parallel backends and from two worker processes."""
    from wldm.eval.run import evaluate_checkpoint
    from wldm.quickstart import PRETRAINED_DIR

    base = [f"checkpoint={PRETRAINED_DIR / 'vbet.pt'}", f"dataset={tiny}", "allow_other_dataset=true",
            "combos=[ODWB,DOWB,BODW]", "videos_per_combo=1", "runs_per_video=2", "max_episode_steps=250",
            "progress=false"]
    batched = evaluate_checkpoint(load_config("eval", base + [f"out_dir={tmp_path / 'a'}"]))
    assert len(batched.episodes) == 6
    outcomes = {(e["ordered"], e["steps"]) for e in batched.episodes}
    assert len(outcomes) > 1 and max(e["ordered"] for e in batched.episodes) >= 1, batched.episodes
    for e in batched.episodes:  # the completion order gives both counts back
        assert e["set"] == len(set(e["completed"]) & set(e["combo"])), e
        assert e["ordered"] == max(k for k in range(5) if is_subsequence(e["combo"][:k], e["completed"])), e
    serial = evaluate_checkpoint(load_config("eval", base + ["backend=serial", f"out_dir={tmp_path / 'b'}"]))
    parallel = evaluate_checkpoint(load_config("eval", base + ["backend=parallel", f"out_dir={tmp_path / 'c'}"]))
    # two local processes of a MultiSyncCollector, 2 + 1 combinations
    workers = evaluate_checkpoint(load_config("eval", base + ["workers=2", f"out_dir={tmp_path / 'd'}"]))
    assert batched.episodes == serial.episodes == parallel.episodes == workers.episodes
    again = evaluate_checkpoint(load_config("eval", base + [f"out_dir={tmp_path / 'e'}"]))
    assert again.episodes == batched.episodes  # and the same again: episodes are fixed by their seeds


def test_an_evaluation_read_back_is_the_one_run_again_on_episodes_that_differ(tiny, tmp_path):
    """reproduce's ``reuse_evals``: a stored evaluation read back, and one run again (``reuse=False``), give the
    same episodes, with a policy that completes tasks (make run's committed V-BET)."""
    from wldm.quickstart import load_pretrained
    from wldm.reproduce.rows import stored_evaluation

    parts = parts_from_checkpoint(load_pretrained("vbet"))
    data = load_dataset(tiny)
    ev = dict(combos=["ODWB", "DOWB", "BODW"], videos_per_combo=1, runs_per_video=2, max_episode_steps=250,
              video_frames=parts.config.video_frames, progress=False)
    calls = []

    def run():
        calls.append(1)
        return evaluate(parts.policy(), data, **ev)

    key = {"eval": {"runs_per_video": 2}}
    first, reused = stored_evaluation(tmp_path / "eval", key, run, reuse=True)
    assert not reused and len({(e["ordered"], e["steps"]) for e in first.episodes}) > 1
    back, reused = stored_evaluation(tmp_path / "eval", key, run, reuse=True)
    assert reused and len(calls) == 1 and back.episodes == first.episodes
    again, reused = stored_evaluation(tmp_path / "eval", key, run, reuse=False)
    assert not reused and len(calls) == 2 and again.episodes == first.episodes
    _, reused = stored_evaluation(tmp_path / "eval", {"eval": {"runs_per_video": 3}}, run, reuse=True)
    assert not reused and len(calls) == 3  # another protocol: evaluated, not read back


def test_split_slots_shares_contiguously():
    from wldm.eval.evaluate import split_slots

    assert split_slots(7, 2) == [range(0, 4), range(4, 7)]
    assert split_slots(2, 4) == [range(0, 1), range(1, 2)]
    assert sum(len(r) for r in split_slots(8, 3)) == 8
    with pytest.raises(ValueError):
        split_slots(3, 0)


def test_run_names_of_table_rows_are_valid_override_values():
    from wldm.config import load_config
    from wldm.reproduce import run_name

    assert run_name("wldm a1=1e-3 a2=10") == "wldm_a1_1e-3_a2_10" and run_name("no MI+") == "no_MI+"
    for spec in load_config("reproduce", []).tables.table8:
        cfg = load_config("train", ["experiment=mw", "method=wldm", f"out_dir=runs/{run_name(spec.label)}", *spec.overrides])
        assert cfg.out_dir == f"runs/{run_name(spec.label)}"


def test_lr_schedule_table_shares_table1s_run_on_the_row_of_each_suites_default():
    from omegaconf import OmegaConf

    from wldm.config import load_config
    from wldm.reproduce.specs import check_rows, row_config, table_entries
    from wldm.train import config_differences

    entries = table_entries(load_config("reproduce", []).tables.lr_schedule)
    for suite, default in (("metaworld", "constant"), ("kitchen", "cosine")):
        check_rows("lr_schedule", suite, entries, [])
        by_label = {label: row_config(suite, method, overrides, []) for label, method, overrides in entries}
        for method in ("wldm", "vbet"):
            table1 = row_config(suite, method, [], [])
            assert table1.lr_schedule == default
            for schedule in ("constant", "cosine"):
                row = by_label[f"{method} lr={schedule}"]
                assert row.lr_schedule == schedule
                # the same training as table1's row (its run is shared) exactly where the schedule is the default
                saved = OmegaConf.to_container(table1, resolve=True)  # as a checkpoint holds it
                assert (not config_differences(saved, row)) == (schedule == default), (suite, method, schedule)
    bad = [("vbet lr=linear", "vbet", ["lr_schedule=linear"])]
    with pytest.raises(ValueError, match=r"row 'vbet lr=linear'.*constant.*cosine"):
        check_rows("mine", "metaworld", bad, [])


def test_kitchen_budget_table_shares_table1s_runs_and_trains_each_longer_row_on_its_own_curve():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import LENGTH_KEYS, check_rows, row_config, table_entries
    from wldm.train import config_differences

    entries = table_entries(load_config("reproduce", []).tables.kitchen_budget)
    check_rows("kitchen_budget", "kitchen", entries, [])
    assert [label for label, _, _ in entries] == ["vbet", "vbet epochs=20", "vbet epochs=40", "wldm", "wldm epochs=20"]
    for label, method, overrides in entries:
        row, table1 = row_config("kitchen", method, overrides, []), row_config("kitchen", method, [], [])
        saved = OmegaConf.to_container(table1, resolve=True)
        # the same training as table1's row but for its length, on the suite's cosine
        assert not config_differences(saved, row), label
        assert row.lr_schedule == "cosine"
        assert row.epochs == (int(label.split("=")[1]) if "=" in label else 10), label
        assert ({k: row.get(k) for k in LENGTH_KEYS} == {k: table1.get(k) for k in LENGTH_KEYS}) == ("=" not in label)


def test_told_order_budget_table_shares_task_frames_run_and_trains_its_longer_row_on_its_own_curve():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import LENGTH_KEYS, check_rows, row_config, table_entries
    from wldm.train import config_differences

    cfg = load_config("reproduce", [])
    entries = table_entries(cfg.tables.told_order_budget)
    check_rows("told_order_budget", "kitchen", entries, [])
    told = [(m, o) for label, m, o in table_entries(cfg.tables.task_frames) if label == "vbet frames=task"]
    assert [(m, o) for _, m, o in entries[:1]] == told  # the 10-epoch row is task_frames' run
    ten = row_config("kitchen", *told[0], [])
    for label, method, overrides in entries:
        row = row_config("kitchen", method, overrides, [])
        assert row.frames == "task" and row.lr_schedule == "cosine", label
        assert not config_differences(OmegaConf.to_container(ten, resolve=True), row), label  # only its length
        assert row.epochs == (20 if "epochs=20" in label else 10), label
        assert ({k: row.get(k) for k in LENGTH_KEYS} == {k: ten.get(k) for k in LENGTH_KEYS}) == (row.epochs == 10)
    with pytest.raises(ValueError, match="train the same run under the profile's overrides"):
        check_rows("told_order_budget", "kitchen", entries, list(cfg.quick.train))


def test_width_window_and_vdt_action_tables_share_table1s_row_and_rows_a_profile_makes_equal_are_refused():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import check_rows, row_config, table_entries
    from wldm.train import config_differences

    cfg = load_config("reproduce", [])
    for table, suite, key in (("kitchen_width", "kitchen", "model.hidden"),
                              ("kitchen_window", "kitchen", "windows.window"),
                              ("vdt_action_dropout", "metaworld", "method.trunk.action_dropout"),
                              ("vdt_action_noise", "metaworld", "method.trunk.action_noise"),
                              ("standardise", "metaworld", "model.standardise_obs"),
                              ("kitchen_standardise", "kitchen", "model.standardise_obs"),
                              ("task_frames", "kitchen", "frames")):
        entries = table_entries(cfg.tables[table])
        check_rows(table, suite, entries, [])
        for label, row_method, overrides in entries:
            row = row_config(suite, row_method, overrides, [])
            table1 = OmegaConf.to_container(row_config(suite, row_method, [], []), resolve=True)
            assert (not config_differences(table1, row)) == (not overrides), label  # the default row is table1's run
            if overrides:  # the label names the table's key first, e.g. "vbet window=40 positions=20"
                assert str(OmegaConf.select(row, key)).lower() == label.split()[1].split("=")[1], label
                for override in overrides:
                    name, value = override.split("=")
                    assert str(OmegaConf.select(row, name)).lower() == value, (label, override)
    # --quick sets every row's epochs and width: the rows that differ only by them would train one run
    with pytest.raises(ValueError, match=r"rows 'vbet' and 'vbet epochs=20' train the same run under the "
                                         r"profile's overrides \['epochs=3'"):
        check_rows("kitchen_budget", "kitchen", table_entries(cfg.tables.kitchen_budget), list(cfg.quick.train))
    with pytest.raises(ValueError, match=r"rows 'vbet' and 'vbet hidden=120' train the same run; expected"):
        check_rows("kitchen_width", "metaworld", table_entries(cfg.tables.kitchen_width), [])  # 120 wide already
    check_rows("table4", "metaworld", table_entries(cfg.tables.table4), list(cfg.quick.train))  # own data: distinct


def test_status_line_gives_each_rows_phase_and_its_training_time_left(tmp_path):
    import time

    from wldm.data.storage import write_json_atomic
    from wldm.reproduce.status import duration_text, set_phase, status_line

    since = time.time() - 1
    (tmp_path / "wldm").mkdir()
    write_json_atomic(tmp_path / "wldm" / "progress.json",
                      {"phase": "train", "step": 13540, "steps": 78960, "steps_per_s": 1.9, "threads": 1})
    set_phase(tmp_path / "vbet", "evaluating")
    line = status_line(["wldm", "vbet", "vdt"], tmp_path, since)
    # 65,420 steps at 1.9/s: 34,432 s
    assert re.fullmatch(r"\[\d\d:\d\d:\d\d\] wldm: step 13540/78960 \(1\.9/s, 9\.6 h left\) \| vbet: evaluating"
                        r" \| vdt: queued", line), line
    write_json_atomic(tmp_path / "wldm" / "progress.json",
                      {"phase": "train", "step": 13540, "steps": 78960, "steps_per_s": 2.8, "threads": 2})
    assert "wldm: step 13540/78960 (2.8/s, 2 threads, 6.5 h left) |" in status_line(["wldm"], tmp_path, since) + " |"
    assert (duration_text(42), duration_text(2640), duration_text(34432)) == ("42 s", "44 min", "9.6 h")
    # a progress file from before this invocation counts as queued
    assert status_line(["wldm"], tmp_path, time.time() + 60).endswith("wldm: queued")


def test_reproduce_status_reads_a_tables_rows_and_commands_without_running_anything(tmp_path, capsys):
    import json

    from omegaconf import OmegaConf

    from wldm.cli import main
    from wldm.reproduce.status import set_phase, table_status

    cfg = load_config("reproduce", [f"out_dir={tmp_path}", f"results_dir={tmp_path / 'results'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.tables.two = ["wldm", "vbet"]
    runs = tmp_path / "runs" / "mw-quick"
    set_phase(runs / "vbet", "evaluating")
    (tmp_path / "two-mw-quick").mkdir()
    (tmp_path / "two-mw-quick" / "commands.json").write_text(json.dumps({"commands": [
        {"started": "2026-01-01T00:00:00Z", "seconds": 3000.0, "finished": False},
        {"started": "2026-01-02T00:00:00Z", "seconds": 600.0, "finished": False}]}))
    text = table_status("two", cfg, quick=True)
    assert re.search(r"wldm: queued \| vbet: evaluating \[\d+ s ago\]$", text.splitlines()[0]), text
    assert text.splitlines()[1] == ("2 command(s) on it, 60 min of wall time, not finished; "
                                    "the last started 2026-01-02T00:00:00Z")
    assert not (tmp_path / "two-mw-quick" / "table.md").exists() and not (runs / "wldm").exists()
    with pytest.raises(ValueError, match="unknown table 'three'"):
        table_status("three", cfg)
    # the command line: the bf16 profile has directories of its own, with nothing in them yet
    assert main(["reproduce", "table1", "--status", f"out_dir={tmp_path}", "precision=bf16"]) == 0
    assert capsys.readouterr().out.strip().endswith("wldm: queued | vbet: queued | vdt: queued | vima: queued")


def test_reproduce_row_runs_the_named_rows_of_a_table_in_the_order_given(tmp_path, capsys):
    from wldm.cli import main
    from wldm.reproduce.specs import select_rows, table_entries

    full = load_config("reproduce", []).tables.table8
    chosen = select_rows("table8", full, ["wldm a1=0.01 a2=10", "wldm a1=0.1 a2=0.1"])
    assert table_entries(chosen) == [table_entries(full)[5], table_entries(full)[0]]  # entries unchanged
    assert main(["reproduce", "table8", "--quick", "--status", "--row", "wldm a1=0.01 a2=10",
                 "--row", "wldm a1=0.1 a2=0.1", f"out_dir={tmp_path}"]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith("] wldm a1=0.01 a2=10: queued | wldm a1=0.1 a2=0.1: queued")
    with pytest.raises(ValueError, match=r"table 'table8' has no row 'wldm a1=0.5'; its rows: \['wldm a1=0.1 a2=0.1'"):
        main(["reproduce", "table8", "--status", "--row", "wldm a1=0.5", f"out_dir={tmp_path}"])
    with pytest.raises(ValueError, match="names a row twice"):
        select_rows("table1", load_config("reproduce", []).tables.table1, ["wldm", "wldm"])


def test_quick_profile_keeps_the_share_of_epochs_of_the_alpha_schedules():
    from wldm.reproduce import row_config

    paper = row_config("metaworld", "wldm", [], [])
    quick = row_config("metaworld", "wldm", [], ["epochs=3"])
    assert (paper.epochs, paper.method.alpha1.start) == (30, 10)
    assert (quick.epochs, quick.method.alpha1.start) == (3, 1.0)  # alpha1 on for the last 2 of 3 epochs
    assert row_config("metaworld", "vbet", [], ["epochs=3"]).method.name == "vbet"


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="two jobs need two cores to share")
def test_with_share_idle_cores_rows_train_runs_of_their_own_and_the_flag_is_checked(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "share_idle_cores=true", "status_every=0"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.every=1"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.uneven = [{"label": "short", "method": "vbet", "overrides": ["max_steps=2"]},
                         {"label": "long", "method": "vbet", "overrides": ["max_steps=300"]}]
    reproduce("uneven", cfg, quick=True, jobs=2)
    share = max(1, os.cpu_count() // 2)
    # each row asked for its threads as it went: a share of the cores, or both shares once the other was done
    # (which row ends first is up to timing; that a row left alone takes the idle cores is checked above)
    for r in ("short", "long"):
        assert json.loads((tmp_path / "runs" / "mw-quick" / r / "progress.json").read_text())["threads"] in {
            share, 2 * share}
    # rows that differ only in their length train runs of their own (none resumes and extends the other's)
    steps = {r: load_checkpoint(tmp_path / "runs" / "mw-quick" / r / "last.pt")["step"] for r in ("short", "long")}
    assert steps == {"short": 2, "long": 300}
    with pytest.raises(ValueError, match="share_idle_cores must be true or false"):
        cfg.share_idle_cores = "yes"
        reproduce("uneven", cfg, quick=True, jobs=2)
    # refused before anything ran: the table's record holds only the command that made it
    commands = json.loads((tmp_path / "uneven-mw-quick" / "commands.json").read_text())["commands"]
    assert [c["finished"] for c in commands] == [True]


def test_reproduce_tables_share_runs_of_the_same_config_and_run_rows_in_parallel(tiny, tmp_path, capsys):
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.first = ["wldm", "vbet"]
    cfg.tables.second = ["wldm"]
    cfg.status_every = 0.2
    first = reproduce("first", cfg, quick=True, jobs=2).read_text()  # two rows at once, in worker processes
    assert "| wldm (ordered) |" in first and "| vbet (ordered) |" in first and "with 2 job(s)" in first
    # while the workers run (their bars off), a status line of every row's phase from its progress.json
    status = re.findall(r"^\[\d\d:\d\d:\d\d\] wldm: (.+) \| vbet: (.+)$", capsys.readouterr().out, re.M)
    phases = {p for line in status for p in line}
    assert status and phases - {"queued"} and phases <= {"queued", "starting", "trained", "evaluating", "done"} | {
        p for p in phases if re.fullmatch(r"step [0-2]/2 \(\d+\.\d/s(, \d+ threads)?(, \d+ s left)?\)", p)}
    progress = json.loads((tmp_path / "runs" / "mw-quick" / "wldm" / "progress.json").read_text())
    assert progress["phase"] == "done" and progress["step"] == progress["steps"] == 2
    # each row keeps its share of the cores (share_idle_cores is off by default)
    assert {json.loads((tmp_path / "runs" / "mw-quick" / r / "progress.json").read_text())["threads"]
            for r in ("wldm", "vbet")} == {max(1, (os.cpu_count() or 1) // 2)}
    # the table's commands: this one, finished
    commands = json.loads((tmp_path / "first-mw-quick" / "commands.json").read_text())["commands"]
    assert len(commands) == 1 and commands[0]["finished"] and commands[0]["seconds"] > 0
    assert "commands in commands.json" not in first
    ckpt = tmp_path / "runs" / "mw-quick" / "wldm" / "last.pt"
    stamp = ckpt.stat().st_mtime_ns
    # an earlier command on the table that was killed after 100 s: this one resumes it, and the wall times add up
    (tmp_path / "second-mw-quick").mkdir()
    (tmp_path / "second-mw-quick" / "commands.json").write_text(json.dumps(
        {"commands": [{"started": "2026-01-01T00:00:00Z", "seconds": 100.0, "finished": False}]}))
    text = reproduce("second", cfg, quick=True).read_text()
    total = re.search(r"; (\d+) s over the 2 commands in commands.json", text)
    assert total and int(total.group(1)) >= 100, text
    assert ckpt.stat().st_mtime_ns == stamp  # finished run reused, not retrained
    # ... and its evaluation of this checkpoint under the same protocol read back
    row = re.search(r"^\| wldm \(ordered\) \|.*$", first, re.M).group(0)
    assert "wldm: " in text and "(run reused, eval reused)" in text and row in text
    assert "vbet" not in text
    cfg.reuse_evals = False  # evaluated again: the same episodes (fixed seeds)
    again = reproduce("second", cfg, quick=True).read_text()
    assert "(run reused, eval only)" in again and row in again
    cfg.reuse_evals = True
    assert (tmp_path / "first-mw-quick" / "table.md").exists() and (tmp_path / "second-mw-quick" / "table.md").exists()
    # a row of the same training config under another label shares the run (table8's default-alpha row)
    cfg.tables.third = [{"label": "wldm default alphas", "method": "wldm", "overrides": ["method.alpha2=10.0"],
                         "grid": {"row": "a1=1e-3", "col": "a2=10"}},
                        {"label": "wldm a2=1", "method": "wldm", "overrides": ["method.alpha2=1.0"],
                         "grid": {"row": "a1=1e-3", "col": "a2=1"}}]
    text = reproduce("third", cfg, quick=True).read_text()
    assert "| | a2=10 | a2=1 |" in text and re.search(r"\| a1=1e-3 \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \|", text)
    assert ckpt.stat().st_mtime_ns == stamp and "wldm default alphas: " in text
    # ... and so does its evaluation: the label names the report and fixes no episode
    assert "(run of wldm reused, eval reused)" in text
    assert not (tmp_path / "runs" / "mw-quick" / "wldm_default_alphas" / "last.pt").exists()
    shared = EvalReport.load(tmp_path / "runs" / "mw-quick" / "wldm_default_alphas" / "eval-sampled")
    own = EvalReport.load(tmp_path / "runs" / "mw-quick" / "wldm" / "eval-sampled")
    assert shared.label == shared.provenance["protocol"]["label"] == "wldm default alphas" and own.label == "wldm"
    assert shared.per_combo() == own.per_combo() and shared.episodes == own.episodes
    assert row.replace("| wldm (ordered)", "| wldm default alphas (ordered)") in text
    cfg.reuse_evals = False  # a shared run's evaluation is run again too, with the same episodes
    again = reproduce("third", cfg, quick=True).read_text()
    assert "(run of wldm reused, eval only)" in again and row.replace("| wldm (ordered)", "| wldm default alphas (ordered)") in again
    cfg.reuse_evals = True
    assert (tmp_path / "runs" / "mw-quick" / "wldm_a2_1" / "last.pt").exists()  # another config trains its own
    # bf16 rows train in their own run directories (a bf16 run never resumes an fp32 one)
    cfg.precision = "bf16"
    reproduce("second", cfg, quick=True)
    assert ckpt.stat().st_mtime_ns == stamp
    assert load_checkpoint(tmp_path / "runs" / "mw-quick-bf16" / "wldm" / "last.pt")["config"]["precision"] == "bf16"
    assert (tmp_path / "second-mw-quick-bf16" / "table.md").exists()
    cfg.precision = "fp16"
    with pytest.raises(ValueError, match=r"precision must be one of \['bf16', 'fp32'\], got 'fp16'"):
        reproduce("second", cfg, quick=True)


def pair_table_cfg(tiny, out: Path, *extra: str, rows: list[str]):
    """A reproduce config whose table ``pair`` lists ``rows``, trained for 2 steps of a tiny model at the quick
    profile and evaluated in a few short episodes, held out and on the training combinations."""
    from omegaconf import OmegaConf

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={out}", f"results_dir={out / 'results'}",
                                    "eval.max_episode_steps=20", "validation.enabled=true",
                                    "validation.videos_per_combo=1", "validation.runs_per_video=1", *extra])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2",
                       "windows.video_frames=16", "windows.future_max=24", "windows.skill_max=4",
                       "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 2}
    cfg.tables.pair = list(rows)
    return cfg


def test_a_table_reads_seeds_back_from_stored_evaluations_whose_runs_are_gone(tiny, tmp_path):
    import shutil

    from wldm.reproduce import reproduce
    from wldm.reproduce.status import table_status
    from wldm.reproduce.table import stored_seeds

    def table_cfg(out: Path, *extra: str):
        return pair_table_cfg(tiny, out, "eval.combos=[ODWB]", "eval.bins=[argmax]", *extra, rows=["wldm", "vbet"])

    first = tmp_path / "first"
    reproduce("pair", table_cfg(first), quick=True)
    before = json.loads((first / "results" / "pair-mw-quick.json").read_text())["rows"]
    # the evaluations kept under names of one's own (as committed to git), the run directories gone
    store = tmp_path / "store"
    store.mkdir()
    runs = first / "runs" / "mw-quick"
    shutil.copy(runs / "wldm" / "eval-argmax" / "results.json", store / "wldm_seed0_heldout.json")
    shutil.copy(runs / "wldm" / "eval-train-argmax" / "results.json", store / "wldm_seed0_train.json")
    (store / "notes.json").write_text(json.dumps({"not": "an evaluation"}))
    shutil.rmtree(first)
    second = tmp_path / "second"
    # --status says which rows the table would read back, and runs nothing
    cfg = table_cfg(second, f"stored_evals=[{store}]")
    status = table_status("pair", cfg, quick=True, stored=stored_seeds("pair", cfg, quick=True))
    assert status.endswith(f"] wldm: read from {store / 'wldm_seed0_heldout.json'} | vbet: queued"), status
    assert not (second / "runs").exists()
    text = reproduce("pair", table_cfg(second, f"stored_evals=[{store}]"), quick=True).read_text()
    after = json.loads((second / "results" / "pair-mw-quick.json").read_text())["rows"]
    assert not (second / "runs" / "mw-quick" / "wldm" / "last.pt").exists()  # read back, not trained
    assert (second / "runs" / "mw-quick" / "vbet" / "last.pt").exists()  # none stored: trained
    assert f"wldm: read from {store / 'wldm_seed0_heldout.json'}" in text
    for key in ("heldout_ordered", "heldout_set", "train_ordered", "train_set"):
        assert after["wldm"][key] == before["wldm"][key]
        assert after["vbet"][key] == before["vbet"][key]  # (vbet: trained again from its seed, the same run)
    # a row that trains something else is not read from them; nor is another seed
    other = tmp_path / "other"
    cfg = table_cfg(other, f"stored_evals=[{store}]", "seeds=[1]")
    cfg.tables.pair = ["wldm"]
    reproduce("pair", cfg, quick=True)
    assert (other / "runs" / "mw-quick" / "wldm_seed1" / "last.pt").exists()
    cfg = table_cfg(other, f"stored_evals=[{store}]")
    cfg.tables.pair = [{"label": "wldm a2=1", "method": "wldm", "overrides": ["method.alpha2=1.0"]}]
    reproduce("pair", cfg, quick=True)
    assert (other / "runs" / "mw-quick" / "wldm_a2_1" / "last.pt").exists()
    # evaluations of two different checkpoints of the same row and seed: which is meant is the user's to say
    twin = json.loads((store / "wldm_seed0_heldout.json").read_text())
    twin["provenance"]["checkpoint_sha256"] = "0" * 64
    (store / "wldm_seed0_heldout_other_machine.json").write_text(json.dumps(twin))
    with pytest.raises(ValueError, match=r"stored_evals: evaluations of 2 different checkpoints match the same row"):
        reproduce("pair", table_cfg(tmp_path / "third", f"stored_evals=[{store}]"), quick=True)
    with pytest.raises(ValueError, match=r"stored_evals: .*missing is not a folder"):  # before anything trains
        reproduce("pair", table_cfg(tmp_path / "fourth", f"stored_evals=[{tmp_path / 'missing'}]"), quick=True)
    with pytest.raises(ValueError, match=r"stored_evals must be a list of folders, got '.*store'"):
        reproduce("pair", table_cfg(tmp_path / "fourth", f"stored_evals={store}"), quick=True)
    assert not (tmp_path / "fourth" / "runs").exists()


def test_a_table_reads_back_the_evaluations_that_wldm_eval_wrote_of_its_checkpoints(tiny, tmp_path):
    """`wldm eval` of a row's checkpoint under the row's protocol (here the sampled bins the table did not
    run) is read back by `stored_evals` as the row's own evaluation would be, its combinations listed where
    the row names the split; a shorter history is not."""
    import shutil

    from wldm.eval.run import evaluate_checkpoint
    from wldm.reproduce import reproduce

    def table_cfg(out: Path, *extra: str):
        return pair_table_cfg(tiny, out, *extra, rows=["wldm"])

    first = tmp_path / "first"
    reproduce("pair", table_cfg(first, "eval.bins=[argmax]"), quick=True)
    run = first / "runs" / "mw-quick" / "wldm"
    store = tmp_path / "store"
    store.mkdir()
    shutil.copy(run / "eval-argmax" / "results.json", store / "heldout_argmax.json")
    shutil.copy(run / "eval-train-argmax" / "results.json", store / "train_argmax.json")

    def wldm_eval(out: str, *extra: str) -> dict:
        evaluate_checkpoint(load_config("eval", [f"checkpoint={run / 'last.pt'}", "sample=true", "max_episode_steps=20",
                                                 "progress=false", f"out_dir={tmp_path / out}", *extra]))
        return json.loads((tmp_path / out / "results.json").read_text())

    held = wldm_eval("held", "combos=test", "videos_per_combo=1", "runs_per_video=2")
    train_combos = wldm_eval("train", "combos=train", "videos_per_combo=1", "runs_per_video=1")
    short = wldm_eval("short", "combos=test", "videos_per_combo=1", "runs_per_video=2", "history=2")
    (store / "heldout_sampled.json").write_text(json.dumps(held))
    (store / "train_sampled.json").write_text(json.dumps(train_combos))
    shutil.rmtree(first)

    both = table_cfg(tmp_path / "second", "eval.bins=[argmax,sampled]", f"stored_evals=[{store}]")
    reproduce("pair", both, quick=True)
    assert not (tmp_path / "second" / "runs" / "mw-quick" / "wldm" / "last.pt").exists()  # read back, not trained
    row = json.loads((tmp_path / "second" / "results" / "pair-mw-quick.json").read_text())["rows"]["wldm"]
    sampled = EvalReport.from_saved(held).summary()
    assert row["by_bins"]["sampled"]["heldout_ordered"] == [sampled["ordered_mean"]]
    assert row["by_bins"]["sampled"]["train_ordered"] == [EvalReport.from_saved(train_combos).summary()["ordered_mean"]]
    # an evaluation that acted with fewer observations than the row does is not the row's
    (store / "heldout_sampled.json").write_text(json.dumps(short))
    reproduce("pair", table_cfg(tmp_path / "third", "eval.bins=[argmax,sampled]", f"stored_evals=[{store}]"),
              quick=True)
    assert (tmp_path / "third" / "runs" / "mw-quick" / "wldm" / "last.pt").exists()


def test_a_table_runs_its_rows_in_order_each_on_the_first_free_worker():
    from wldm.reproduce.estimate import schedule

    assert schedule([3, 1, 1, 1], jobs=2) == 3  # the long row on one worker, the three short ones on the other
    assert schedule([1, 3, 1], jobs=2) == 3
    assert schedule([2, 2, 2], jobs=2) == 4
    assert schedule([2, 2, 2], jobs=1) == 6
    with pytest.raises(ValueError, match="positive number of workers"):
        schedule([1], jobs=0)


def test_estimate_times_each_row_briefly_projects_its_full_size_and_keeps_no_run(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.reproduce.estimate import estimate, measure_row
    from wldm.reproduce import row_config

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "estimate.steps=10", "estimate.warmup=1"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=5", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 4}
    cfg.tables.pair = ["wldm", {"label": "no MI+", "method": "wldm_no_mi_plus"}]
    ev = {"combos": ["ODWB"], "videos_per_combo": 1, "runs_per_video": 4, "max_episode_steps": 20}
    row = measure_row("wldm", "wldm", [], suite="metaworld", data_dir=tiny, scratch=tmp_path / "scratch", seed=0,
                      extra_train=list(cfg.quick.train), ev=ev, threads=1, steps=10, warmup=1, eval_runs=1)
    # 5 planned steps (max_steps): 1 warm-up step, the 4 left timed
    assert (row.steps, row.measured_steps, row.eval_fraction, row.threads) == (5, 4, 0.25, 1)
    assert row.step_seconds > 0 and row.setup_seconds > 0 and row.eval_seconds > 0
    assert row.seconds == pytest.approx(row.setup_seconds + 5 * row.step_seconds + row.eval_seconds)
    assert row_config("metaworld", "wldm", [], list(cfg.quick.train)).max_steps == 5

    path = estimate("pair", cfg, quick=True, jobs=2)  # both rows at once, in worker processes
    assert path == tmp_path / "pair-mw-quick" / "estimate.md"
    text = path.read_text()
    assert re.search(r"Estimated wall time of `pair` \(metaworld, fp32\) with 2 job\(s\): \*\*\d+\.\d h\*\*", text)
    for label in ("wldm", "no MI+"):  # each row: threads, planned and timed steps, then its rate and times
        assert re.search(rf"^\| {re.escape(label)} \| {max(1, os.cpu_count() // 2)} \| 5 \| 4 \| \d+\.\d{{3}} \|",
                         text, re.M), text
    assert "ran 0.25 of the protocol's runs per video" in text
    # nothing trained is kept: no run directory, no scratch left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair-mw-quick", "scratch"]
    assert list((tmp_path / "pair-mw-quick").iterdir()) == [path]

    cfg.tables.other = [{"label": "40", "method": "wldm", "data": {"path": str(tmp_path / "none"),
                                                                  "demos_per_combo": 40}}]
    with pytest.raises(ValueError, match=r"needs its datasets on disk; missing: \['.*none'\]"):
        estimate("other", cfg, quick=True)


@pytest.mark.parametrize("suite", ["mw", "kitchen"])
def test_every_method_trains_with_cbets_decoder_dropout_and_no_weight_decay(tiny, suite):
    for method in METHODS:
        cfg = load_config("train", [f"experiment={suite}", f"method={method}"])
        assert cfg.method.offset_loss_scale == 1000.0 and cfg.method.focal_gamma == 2.0, method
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


def test_reproduce_trains_each_row_per_seed_and_writes_the_results_json(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.data.storage import file_sha256
    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "seeds=[0,1]", f"results_dir={tmp_path / 'results'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.seeded = cfg.tables.refused = ["vbet"]
    cfg.validation.enabled = True
    cfg.validation.videos_per_combo, cfg.validation.runs_per_video = 1, 2  # the tiny dataset: 1 demo per combination
    text = reproduce("seeded", cfg, quick=True).read_text()
    runs = tmp_path / "runs" / "mw-quick"
    # one run per seed: seed 0 in the row's own directory (as one-seed tables), seed 1 beside it
    assert load_checkpoint(runs / "vbet" / "last.pt")["seed"] == 0
    assert load_checkpoint(runs / "vbet_seed1" / "last.pt")["seed"] == 1
    assert "| vbet seed1 (ordered) |" in text and "Action bins: argmax (also evaluated: sampled" in text
    assert re.search(r"^\| vbet \| sampled \| 0, 1 \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d / \d\.\d\d \|", text, re.M)
    saved = json.loads((tmp_path / "results" / "seeded-mw-quick.json").read_text())
    own = json.loads((tmp_path / "seeded-mw-quick" / "results.json").read_text())
    # merged into the (empty) results_dir: the table as it is, with where its seeds came from
    assert saved.pop("sources") == [{"commit": own["commit"], "machine": own["machine"], "date": own["date"],
                                     "rows": {label: row["seeds"] for label, row in own["rows"].items()}}]
    assert saved == own
    assert {k: saved[k] for k in ("table", "suite", "profile")} == {"table": "seeded", "suite": "metaworld",
                                                                    "profile": "quick"}
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?|unknown", saved["commit"])
    assert saved["protocol"]["bins"] == ["argmax", "sampled"] and saved["protocol"]["eval"]["runs_per_video"] == 1
    row = saved["rows"]["vbet"]
    assert row["seeds"] == [0, 1] and row["bins"] == "argmax" and set(row["by_bins"]) == {"sampled", "argmax"}
    # each value is the Avg over combinations of that seed's own evaluation
    for mode in ("sampled", "argmax"):
        for i, run in enumerate(("vbet", "vbet_seed1")):
            held = json.loads((runs / run / f"eval-{mode}" / "results.json").read_text())["summary"]
            train = json.loads((runs / run / f"eval-train-{mode}" / "results.json").read_text())["summary"]
            values = row["by_bins"][mode]
            made = json.loads((runs / run / f"eval-{mode}" / "results.json").read_text())["provenance"]
            assert made["seed"] == i and made["protocol"]["bins"] == mode and made["protocol"]["combos"] == ["ODWB"]
            assert made["checkpoint_sha256"] == file_sha256(runs / run / "last.pt") and made["commit"] == saved["commit"]
            assert json.loads((runs / run / f"eval-train-{mode}" / "results.json").read_text())["provenance"][
                "protocol"]["runs_per_video"] == 2
            assert values["heldout_ordered"][i] == held["ordered_mean"]
            assert values["heldout_set"][i] == held["set_mean"]
            assert values["train_ordered"][i] == train["ordered_mean"] and values["train_set"][i] == train["set_mean"]
    assert row["heldout_ordered"] == row["by_bins"]["argmax"]["heldout_ordered"]
    assert len(row["train_set"]) == 2
    cfg.seeds = [0, 0]  # refused before anything is written
    with pytest.raises(ValueError, match=r"seeds must be a list of distinct integers, got \[0, 0\]"):
        reproduce("refused", cfg, quick=True)
    cfg.seeds, cfg.eval.bins = [0], ["greedy"]
    with pytest.raises(ValueError, match=r"eval.bins must list distinct ways of picking the bin from \['argmax', 'sampled'\]"):
        reproduce("refused", cfg, quick=True)
    assert not (tmp_path / "refused-mw-quick").exists()


def test_reproduce_reports_the_floor_per_seed_and_reuses_it(tiny, tmp_path):
    """With ``floor.enabled`` the table trains the state-only floor once per seed on its dataset; the table
    JSON's ``floor`` holds each seed's own floor.json values, a rerun reads them back, a changed setting
    trains again, and an unknown setting is refused before anything is written."""
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                                    "eval.max_episode_steps=10", "eval.combos=[ODWB]", "seeds=[0,1]",
                                    "eval.bins=[argmax]", "floor.enabled=true",
                                    "floor.settings={steps: 3, batch_size: 8, hidden: 16, runs_per_video: 1, "
                                    "max_episode_steps: 10}"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=1", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.floored = cfg.tables.refused = ["vbet"]
    text = reproduce("floored", cfg, quick=True).read_text()
    runs = tmp_path / "runs" / "mw-quick"
    floor = json.loads((tmp_path / "results" / "floored-mw-quick.json").read_text())["floor"]
    assert floor["seeds"] == [0, 1] and floor["runs"] == ["floor_seed0", "floor_seed1"]
    assert floor["settings"]["steps"] == 3 and "seed" not in floor["settings"]
    for i in (0, 1):
        record = json.loads((runs / f"floor_seed{i}" / "floor.json").read_text())
        assert record["config"]["seed"] == i and record["config"]["hidden"] == 16
        assert floor["train_ordered"][i] == record["summary"]["ordered_mean"]
        assert floor["train_set"][i] == record["summary"]["set_mean"]
        assert floor["first_task"][i] == record["first_task_rate"]
    assert "Floor (`wldm floor`: state-only BC told the order, MLP 2 x 16, 3 steps of 8 at lr 0.001 (cosine)" in text
    stamp = (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns
    reproduce("floored", cfg, quick=True)
    assert (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns == stamp  # read back, not trained again
    saved = json.loads((runs / "floor_seed1" / "floor.json").read_text())
    del saved["config"]["input_noise"], saved["config"]["lr_schedule"]  # as written before these existed: their defaults
    (runs / "floor_seed1" / "floor.json").write_text(json.dumps(saved))
    stamp = (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns
    reproduce("floored", cfg, quick=True)
    assert (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns == stamp
    cfg.floor.settings.steps = 4
    reproduce("floored", cfg, quick=True)
    assert json.loads((runs / "floor_seed1" / "floor.json").read_text())["config"]["steps"] == 4
    cfg.floor.settings = {"seed": 3}
    with pytest.raises(ValueError, match=r"floor.settings: unknown \['seed'\].*the seeds are the table's"):
        reproduce("refused", cfg, quick=True)
    cfg.floor.settings, cfg.floor.enabled = {}, "yes"
    with pytest.raises(ValueError, match="floor.enabled must be true or false, got 'yes'"):
        reproduce("refused", cfg, quick=True)
    assert not (tmp_path / "refused-mw-quick").exists()


def test_grid_gives_one_seeds_avg_over_combinations_and_several_seeds_mean_over_seeds():
    from wldm.reproduce.report import grid_lines

    def report(*ordered: int) -> EvalReport:  # one episode per combination, its ordered count
        combos = ["ODWB", "DOBW"][: len(ordered)]
        return EvalReport("metaworld", combos, [{"combo": c, "video": 0, "run": 0, "ordered": o, "set": 4, "steps": 10}
                                                for c, o in zip(combos, ordered)])

    spec = [{"label": "a", "method": "wldm", "grid": {"row": "a1=1", "col": "a2=1"}},
            {"label": "b", "method": "wldm", "grid": {"row": "a1=1", "col": "a2=2"}}]
    one = grid_lines(spec, [[report(1, 3)], [report(4, 4)]])
    assert "over the held-out combinations" in one[0] and one[-1] == "| a1=1 | 2.00 ± 1.00 | 4.00 ± 0.00 |"
    seeds = grid_lines(spec, [[report(1, 3), report(4, 4)], [report(0, 0), report(2, 2)]])  # Avgs 2, 4 and 0, 2
    assert "over training seeds" in seeds[0] and seeds[-1] == "| a1=1 | 3.00 ± 1.00 | 1.00 ± 1.00 |"
    assert grid_lines([spec[0], {"label": "c", "method": "vbet"}], [[report(1)], [report(2)]]) == []
    with pytest.raises(ValueError, match="1 rows of reports for the spec's 2 rows"):
        grid_lines(spec, [[report(1)]])


def test_report_averages_per_combination_then_over_combinations():
    from wldm.eval.evaluate import EvalReport

    episodes = [{"combo": "ODWB", "video": 0, "run": r, "ordered": o, "set": s, "steps": 10}
                for r, (o, s) in enumerate([(0, 1), (2, 2), (4, 4)])]
    episodes += [{"combo": "DOBW", "video": 0, "run": r, "ordered": o, "set": s, "steps": 10}
                 for r, (o, s) in enumerate([(1, 3), (3, 3)])]
    report = EvalReport("metaworld", ["ODWB", "DOBW"], episodes)
    # per combination: ODWB ordered (0+2+4)/3 = 2, set 7/3; DOBW ordered 2, set 3
    assert report.per_combo() == {"ODWB": {"ordered": 2.0, "set": 7 / 3, "episodes": 3},
                                  "DOBW": {"ordered": 2.0, "set": 3.0, "episodes": 2}}
    s = report.summary()  # the paper's Avg: mean +- (population) std over the combinations' means
    assert s["ordered_mean"] == 2.0 and s["ordered_std"] == 0.0
    assert s["set_mean"] == pytest.approx(8 / 3) and s["set_std"] == pytest.approx(1 / 3)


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


def test_by_first_task_groups_the_episodes_by_the_demanded_first_task():
    from wldm.analyze.orders import by_first_task

    episodes = [{"combo": "MBTH", "completed": "MB", "ordered": 2}, {"combo": "MKBS", "completed": "K", "ordered": 0},
                {"combo": "MKBS", "completed": "", "ordered": 0}, {"combo": "KBTH", "completed": "KBT", "ordered": 3}]
    assert by_first_task(episodes) == {"M": {"episodes": 3, "ordered": 2 / 3, "first_done": 1 / 3},
                                       "K": {"episodes": 1, "ordered": 3.0, "first_done": 1.0}}
    with pytest.raises(KeyError, match="'combo', 'completed' and 'ordered'"):
        by_first_task([{"combo": "MBTH", "completed": "M"}])


def test_by_task_in_order_counts_each_task_once_its_turn_has_come():
    from wldm.analyze.orders import by_task_in_order

    episodes = [{"combo": "MBTH", "completed": c} for c in ("MBTH", "MBT", "MK", "", "KM")]
    # M's turn comes in all 5 (done in 4: "KM" passes over the kettle, never demanded), B's in 4 (done in 2),
    # T's in 2 (2), H's in 2 (1); "MK" attempts B and never does it
    assert by_task_in_order(episodes) == {"M": {"attempts": 5, "done": 4, "rate": 0.8},
                                          "B": {"attempts": 4, "done": 2, "rate": 0.5},
                                          "T": {"attempts": 2, "done": 2, "rate": 1.0},
                                          "H": {"attempts": 2, "done": 1, "rate": 0.5}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        by_task_in_order([{"combo": "MBTH", "ordered": 1}])


def test_by_prefix_counts_each_step_of_an_order_and_splits_the_prefixes_no_training_order_begins_with():
    from wldm.analyze.orders import by_prefix, novel_prefixes, whole_orders

    episodes = [{"combo": "BDOW", "completed": c} for c in ("BDOW", "BDW", "BO", "", "DB")]
    episodes += [{"combo": "BODW", "completed": c} for c in ("BOD", "B")]
    prefixes = by_prefix(episodes)
    # an episode's step is attempted once the steps before it were done in order ("BO" attempts BD, fails it;
    # "DB" did D before its turn: it fails B)
    assert prefixes == {"B": {"attempts": 7, "done": 5, "rate": 5 / 7}, "BD": {"attempts": 3, "done": 2, "rate": 2 / 3},
                        "BDO": {"attempts": 2, "done": 1, "rate": 0.5}, "BDOW": {"attempts": 1, "done": 1, "rate": 1.0},
                        "BO": {"attempts": 2, "done": 1, "rate": 0.5}, "BOD": {"attempts": 1, "done": 1, "rate": 1.0},
                        "BODW": {"attempts": 1, "done": 0, "rate": 0.0}}
    # BODW is a training order: B, BO, BOD, BODW are seen; BD, BDO, BDOW begin none
    assert novel_prefixes(prefixes, ["BODW", "ODBW"]) == {"seen": {"attempts": 11, "done": 7, "rate": 7 / 11},
                                                          "novel": {"attempts": 6, "done": 4, "rate": 4 / 6}}
    assert novel_prefixes({}, ["BODW"])["novel"] == {"attempts": 0, "done": 0, "rate": None}
    # BDOW shown: done as demanded once, as the training order BODW once, as BWOD (no training order) once
    # (a task outside the demanded ones, as Kitchen records them, is no part of the order done)
    episodes += [{"combo": "BDOW", "completed": c} for c in ("BODW", "BWOD")] + [{"combo": "BODW", "completed": "BOKDW"}]
    assert whole_orders(episodes, ["BODW", "ODBW"]) == {
        "BDOW": {"episodes": 7, "complete": 3, "demanded": 1, "other_seen": 1},
        "BODW": {"episodes": 3, "complete": 1, "demanded": 1, "other_seen": 0}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        by_prefix([{"combo": "MBTH", "ordered": 1}])


@pytest.mark.parametrize("suite_name", ["metaworld", "kitchen"])
def test_the_tasks_done_in_turn_are_the_ordered_success_count_when_the_demanded_ones_came_in_order(suite_name):
    from wldm.envs.tasks import get_suite, ordered_success_count
    from wldm.eval.evaluate import completion_order
    from wldm.analyze.orders import by_prefix, by_task_in_order, done_in_turn

    suite = get_suite(suite_name)
    rng = np.random.default_rng(0)
    episodes, ordered, in_order = [], [], []
    for _ in range(400):
        demanded = rng.permutation(suite.n_tasks)[:4]
        demanded = demanded if suite.ordered else np.sort(demanded)  # Kitchen's combinations: canonical order
        # distinct completion steps (ties are ordered by task id, not by the demand), some tasks never done
        steps = np.where(rng.random(suite.n_tasks) < 0.7, rng.permutation(suite.n_tasks), -1)
        combo, completed = suite.format(demanded.tolist()), completion_order(torch.as_tensor(steps), suite)
        episodes.append({"combo": combo, "completed": completed})
        ordered.append(int(ordered_success_count(steps, demanded)))
        came_in_order = combo.startswith("".join(t for t in completed if t in combo))
        in_order.append(came_in_order)
        n = done_in_turn(combo, completed)
        assert n == ordered[-1] if came_in_order else n <= ordered[-1], (combo, completed, n, ordered[-1])
    assert 0 < sum(ordered) < 4 * len(episodes) and len(set(ordered)) == 5
    # both kinds occur, and on Kitchen some episodes in order did a task outside the demanded ones
    assert 0 < sum(in_order) < len(episodes)
    if suite_name == "kitchen":
        assert any(ok and any(t not in e["combo"] for t in e["completed"]) and o > 0
                   for e, ok, o in zip(episodes, in_order, ordered))
    in_turn = [done_in_turn(e["combo"], e["completed"]) for e in episodes]
    assert sum(t["done"] for t in by_task_in_order(episodes).values()) == sum(in_turn)
    assert sum(t["done"] for t in by_prefix(episodes).values()) == sum(in_turn)
    # a step is attempted by every episode that did the ones before it in turn, and by none that did not
    assert sum(t["attempts"] for t in by_prefix(episodes).values()) == sum(min(n + 1, 4) for n in in_turn)


def test_missed_turns_say_whether_the_policy_chose_another_task_or_completed_nothing_more():
    from wldm.analyze.orders import missed_turns

    done = ("MBTH", "MK", "MT", "M", "", "KM", "MKB", "MBKT", "HM")
    episodes = [{"combo": "MBTH", "completed": c} for c in done]
    # B missed 4 times: "MK" went on with the kettle (never demanded), "MT" with T out of its turn, "M" and "KM"
    # with nothing; M missed by "" (nothing) and "HM" (H before its turn); T by "MKB", H by "MBKT"
    assert missed_turns(episodes) == {
        "B": {"missed": 4, "other_demanded": 1, "outside": 1, "nothing": 2},
        "M": {"missed": 2, "other_demanded": 1, "outside": 0, "nothing": 1},
        "T": {"missed": 1, "other_demanded": 0, "outside": 0, "nothing": 1},
        "H": {"missed": 1, "other_demanded": 0, "outside": 0, "nothing": 1}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        missed_turns([{"combo": "MBTH", "ordered": 1}])


def test_second_task_choices_splits_the_episodes_that_did_the_first_task_by_what_came_next():
    from wldm.analyze.orders import second_task_choices

    episodes = [{"combo": "MBTH", "completed": c} for c in ("MK", "MKB", "MB", "M", "", "KM", "MS")]
    choices = second_task_choices(episodes)
    assert choices == {"episodes": 7, "first_done": 5, "right_second": 1, "other_second": 3, "nothing_more": 1,
                       "pairs": {"MB -> MK": 2, "MB -> MB": 1, "MB -> MS": 1}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        second_task_choices([{"combo": "MBTH", "ordered": 1}])


def test_first_completion_position_says_which_of_the_demanded_tasks_an_episode_did_first():
    from wldm.analyze.orders import first_completion_position

    episodes = [{"combo": "BDOW", "completed": c} for c in ("DOW", "D", "BD", "", "WB")]
    episodes += [{"combo": "ODWB", "completed": c} for c in ("ODWB", "O")]
    assert first_completion_position(episodes) == {
        "B": {"1": 0.2, "2": 0.4, "3": 0.0, "4": 0.2, "none": 0.2, "episodes": 5},
        "O": {"1": 1.0, "2": 0.0, "3": 0.0, "4": 0.0, "none": 0.0, "episodes": 2}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        first_completion_position([{"combo": "MBTH", "ordered": 1}])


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
