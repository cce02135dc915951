"""Evaluation: the expert's score, `wldm eval`'s files and refusals, env backends and workers, rollout videos."""

import json
from pathlib import Path

import pytest
import torch

from tiny_runs import small_cfg
from wldm.config import load_config
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.envs.metaworld_expert import MetaWorldExpertPolicy
from wldm.eval import evaluate
from wldm.eval.evaluate import EvalReport
from wldm.train import load_checkpoint, parts_from_checkpoint, train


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
