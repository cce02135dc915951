"""Rollout videos: the demonstration beside the policy's rollout, with the running success count."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw

from wldm.atomic import atomic_path
from wldm.envs.tasks import get_suite


def demo_frames(split, index: int, size: int = 128, camera: str | None = None) -> np.ndarray:
    """Pixel frames ``[T, H, W, 3]`` of a stored demonstration.

    State-only datasets are rendered by replaying the stored actions in the env of the
    demonstration's episode seed (replays are exact, see the dataset tests).
    """
    from wldm.envs import make_env

    suite = get_suite(split.suite_name)
    combo = suite.format(split.episodes["tasks"][index].tolist())
    episode = split.episode(index)
    env = make_env(suite=split.suite_name, tasks=combo, pixels=True, image_size=size, camera=camera,
                   episode_plan=[(combo, int(split.episodes["seed"][index]))])
    td = env.reset()
    frames = [td["pixels"].permute(1, 2, 0).numpy()]
    for t in range(episode.shape[0] - 1):
        td["action"] = episode["action"][t]
        td = env.step(td)["next"]
        frames.append(td["pixels"].permute(1, 2, 0).numpy())
    env.close()
    return np.stack(frames)


def record_rollout(policy, split, index: int, *, seed: int = 0, max_episode_steps: int = 1000, size: int = 128,
                   video_frames: int = 64, frames: str = "state", camera: str | None = None) -> dict:
    """One episode of ``policy`` conditioned on demonstration ``index`` of ``split``, with its frames."""
    from wldm.envs import make_env

    suite = get_suite(split.suite_name)
    combo = suite.format(split.episodes["tasks"][index].tolist())
    videos = split.demo_videos(frames=frames)
    env = make_env(suite=split.suite_name, tasks=combo, pixels=True, image_size=size, camera=camera, seed=seed,
                   demos=[videos[index]], demo_frames=video_frames, max_episode_steps=max_episode_steps)
    if hasattr(policy, "reset"):
        policy.reset()
    ro = env.rollout(max_episode_steps, policy, break_when_any_done=True)
    env.close()
    pixels = torch.cat([ro["pixels"][:1], ro["next", "pixels"]]).permute(0, 2, 3, 1).numpy()
    counts = torch.cat([ro["success_count"][:1], ro["next", "success_count"]]).numpy()
    return {"combo": combo, "frames": pixels, "success_count": counts}


def side_by_side(demo: np.ndarray, rollout: np.ndarray, counts: np.ndarray, combo: str, path: str | Path,
                 fps: int = 20, stride: int = 4) -> Path:
    """Write ``demo | rollout`` frames with captions as a GIF (or MP4 if ``path`` ends with .mp4).

    The demonstration is played at its own pace and holds its last frame; every
    ``stride``-th step is kept.
    """
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(rollout)
    out = []
    for t in range(0, n, stride):
        left = demo[min(t, len(demo) - 1)]
        canvas = Image.fromarray(np.concatenate([left, rollout[t]], axis=1))
        draw = ImageDraw.Draw(canvas)
        draw.text((3, 2), f"demo {combo}", fill=(255, 255, 255))
        draw.text((left.shape[1] + 3, 2), f"policy: {int(counts[t])}/{len(combo)} in order", fill=(255, 255, 0))
        out.append(np.asarray(canvas))
    with atomic_path(path) as tmp:
        if path.suffix == ".mp4":
            imageio.mimwrite(tmp, out, fps=fps)
        else:
            imageio.mimwrite(tmp, out, duration=1000 / fps, loop=0)
    return path
