"""What ``h_v`` knows: linear probes for the current and the next task, and its trajectory over time.

The paper (Appendix C, Figure 3) plots ``h_v`` over time. Our demonstrations carry the
ground-truth current task, so we also measure how well a linear probe reads the
current task, the next task and the previous task of the video from ``h_v`` (on
held-out demonstrations), against the majority-class rate.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import torch

from wldm.data.windows import WindowSpec
from wldm.modules.heads import decoder_state


def demo_orders(split) -> list[str]:
    """The demanded order of each of ``split``'s demonstrations, as the suite writes it (e.g. ``"BDOW"``)."""
    from wldm.envs.tasks import get_suite

    suite = get_suite(split.suite_name)
    return [suite.format(row) for row in split.episodes["tasks"].tolist()]


def spread_demos(split, n: int | None = None) -> list[int]:
    """Indices of ``n`` of ``split``'s demonstrations (all if ``None``), taken in turn from each of its
    orders: a split stores its demonstrations order by order, so its first ``n`` would be one or two orders."""
    by_order: dict[tuple, list[int]] = {}
    for e, order in enumerate(split.episodes["tasks"].tolist()):
        by_order.setdefault(tuple(order), []).append(e)
    turns = [e for group in itertools.zip_longest(*by_order.values()) for e in group if e is not None]
    return turns if n is None else turns[:n]


@torch.no_grad()
def representations(encoder, split, *, window: int, video_frames: int, frames: str = "state",
                    max_demos: int | None = None, chunk: int = 256) -> dict[str, np.ndarray]:
    """``h_v`` (the mean) at every step of the split's demonstrations, conditioned on their own video
    (``max_demos`` of them spread over its orders, :func:`spread_demos`)."""
    spec = WindowSpec(window=window, video_frames=video_frames, frames=frames)
    sampler = split.sampler(1, spec=spec)
    g = torch.Generator().manual_seed(0)
    H, obs, cur, ep, ts, order = [], [], [], [], [], []
    for e in spread_demos(split, max_demos):
        T = int(split.episodes["length"][e])
        for s in range(0, T, chunk):
            t = torch.arange(s, min(s + chunk, T))
            b = sampler.gather(torch.full_like(t, e), t, g)
            video = b["demo", "video"] if encoder.sees_video else None
            vmask = b["demo", "mask"] if encoder.sees_video else None
            loc, _ = encoder(b["observation"], b["mask"], video, vmask, b["action"])
            H.append(loc[:, -1].numpy())
            obs.append(b["observation"][:, -1].numpy())
            cur.append(b["current_task"][:, -1].numpy())
            ep.append(np.full(len(t), e))
            ts.append(t.numpy())
            order.append(np.repeat(split.episodes["tasks"][e][None].numpy(), len(t), 0))
    cur_a, order_a = np.concatenate(cur), np.concatenate(order)
    pos = np.array([list(o).index(c) for o, c in zip(order_a, cur_a)])
    n_t = order_a.shape[1]
    nxt = np.where(pos + 1 < n_t, order_a[np.arange(len(pos)), np.minimum(pos + 1, n_t - 1)], -1)
    prv = np.where(pos > 0, order_a[np.arange(len(pos)), np.maximum(pos - 1, 0)], -1)
    return {"h": np.concatenate(H), "observation": np.concatenate(obs), "current": cur_a, "next": nxt, "previous": prv, "episode": np.concatenate(ep),
            "t": np.concatenate(ts)}


def _windows_at(split, sampler, demos: torch.Tensor, t: int):
    """The windows of the demonstrations ``demos`` ``[n]`` of ``split`` at step ``t``, clipped to each one's length."""
    at = demos.new_full(demos.shape, t).minimum(split.episodes["length"][demos] - 1)  # [n]
    return sampler.gather(demos, at, torch.Generator().manual_seed(0))


def _last_step(encoder, head, b, demo=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """``(loc [n, D], scale [n, D], decoder state)`` of ``encoder`` at the last step of the windows ``b``,
    conditioned on ``demo`` (a ``("demo", ...)`` sub-tensordict; ``None``: the windows' own videos)."""
    demo = b["demo"] if demo is None else demo
    loc, scale = encoder(b["observation"], b["mask"], demo["video"] if encoder.sees_video else None,
                         demo["mask"] if encoder.sees_video else None, b["action"])
    return loc[:, -1], scale[:, -1], decoder_state(encoder, head, b["observation"][:, -1])


@torch.no_grad()
def video_dependence(parts, split, steps: tuple[int, ...] = (0, 15, 30, 60), max_demos: int | None = None) -> dict:
    """Does the policy act on its video? At each step of ``steps``, every demonstration of ``split`` is
    acted on (argmax bins, as evaluated) twice: with its own video, and with the video of a demonstration
    whose order starts with another task. Per first task of the demonstrations (a letter) and step:
    ``own_mse`` and ``swapped_mse``, the actions' squared error against the labels (mean over
    demonstrations and action dimensions), and ``change``, the squared distance between the two actions.

    At step 0 all demonstrations start from one pose, so only the video says which task comes first:
    a policy that ignores it has ``change`` 0 there and does one first task whatever it is shown.
    """
    from wldm.envs.tasks import get_suite

    cfg = parts.config
    encoder, head = parts.encoder.module.eval(), parts.action_head.eval()
    spec = WindowSpec(window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames)
    sampler = split.sampler(1, spec=spec)
    first = split.episodes["tasks"][:, 0]  # [E]
    letters = get_suite(split.suite_name).letters
    out: dict[str, dict[int, dict[str, float]]] = {}
    for task in first.unique().tolist():
        own = (first == task).nonzero().flatten()[:max_demos]  # [n]
        others = (first != task).nonzero().flatten()
        if not len(others):
            continue
        swap = others[torch.arange(len(own)) % len(others)]  # [n]
        # the whole demonstration video, whatever the step it is gathered at
        video = sampler.gather(swap, torch.zeros_like(swap), torch.Generator().manual_seed(0))["demo"]
        per_step = {}
        for t in steps:
            b = _windows_at(split, sampler, own, t)
            acts = []
            for demo in (b["demo"], video):
                loc, _, state = _last_step(encoder, head, b, demo)
                acts.append(head.act(loc, state=state))  # [n, A]
            label = b["action"][:, -1]  # [n, A]
            per_step[int(t)] = {"own_mse": float((acts[0] - label).pow(2).mean()),
                                "swapped_mse": float((acts[1] - label).pow(2).mean()),
                                "change": float((acts[0] - acts[1]).pow(2).mean()), "demos": len(own)}
        out[letters[task]] = per_step
    return out


@torch.no_grad()
def opening_error(parts, split, steps: tuple[int, ...] = tuple(range(0, 80, 4)), draws: int = 4,
                  seed: int = 0) -> dict[str, dict[str, float]]:
    """The policy's open-loop action error at the start of each demonstrated order: every demonstration of
    ``split`` is acted on (argmax bins, as evaluated; its own video) at the expert's states of ``steps``
    (clipped to its length), and per order (its letters, e.g. ``"BWOD"``) ``mse`` is the squared error
    against the labels (mean over demonstrations, steps and action dimensions), with ``demos`` counted;
    ``mse_sampled`` the same acting on ``draws`` samples ``loc + scale * eps`` of ``h_v`` (as BC trains the
    head), and ``scale`` the posterior's std there (mean over its dimensions; 0 for a deterministic encoder);
    ``bin_probability``, the head's softmax mass on the expert's bin (its action's k-means cluster, on
    ``h_v``'s mean), and ``bin_accuracy``, how often the argmax is that bin.

    Where every demonstration starts from one pose (Meta-World's composed scene), at step 0 only the video
    says where to go: ``steps=(0,)`` measures how surely the policy reads its first task from the video.

    Closed loop, an opening the policy gets wrong sends every later task astray; open loop on the
    training split, a large error for one order says the policy has not learned that order's start from
    its own demonstrations (not a generalisation failure).
    """
    cfg = parts.config
    encoder, head = parts.encoder.module.eval(), parts.action_head.eval()
    sampler = split.sampler(1, spec=WindowSpec(window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames))
    orders = demo_orders(split)
    noise = torch.Generator().manual_seed(seed)
    out: dict[str, dict[str, float]] = {}
    for order in dict.fromkeys(orders):
        demos = torch.tensor([e for e, o in enumerate(orders) if o == order])  # [n]
        errors, sampled, scales, expert_p, expert_hit = [], [], [], [], []
        for t in steps:
            b = _windows_at(split, sampler, demos, t)
            loc, scale, state = _last_step(encoder, head, b)  # [n, D], [n, D]
            label = b["action"][:, -1]  # [n, A]
            logits, offsets = head(loc, state)  # [n, K], [n, K, A]
            acted = head.reconstruct(logits.argmax(-1), offsets)  # [n, A]: head.act's argmax action
            errors.append((acted - label).pow(2).mean(-1))  # [n]
            expert_bin, _ = head.kmeans(label)  # [n]
            expert_p.append(logits.softmax(-1).gather(-1, expert_bin[:, None]).squeeze(-1))  # [n]
            expert_hit.append((logits.argmax(-1) == expert_bin).float())  # [n]
            draw = [head.act(loc + scale * torch.randn(loc.shape, generator=noise), state=state) for _ in range(draws)]
            sampled.append(torch.stack([(a - label).pow(2).mean(-1) for a in draw]).mean(0))  # [n]
            scales.append(scale.mean(-1))  # [n]
        out[order] = {"mse": float(torch.stack(errors).mean()), "mse_sampled": float(torch.stack(sampled).mean()),
                      "scale": float(torch.stack(scales).mean()), "bin_probability": float(torch.stack(expert_p).mean()),
                      "bin_accuracy": float(torch.stack(expert_hit).mean()), "demos": len(demos)}
    return out


@torch.no_grad()
def bottleneck_noise(parts, split, steps: tuple[int, ...] = (0, 20, 40), draws: int = 4, seed: int = 0) -> dict:
    """How much of ``h_v`` the noise of the information bottleneck hides, per step of ``steps``.

    Every demonstration of ``split`` is encoded with its own video at step ``t`` (clipped to its
    length). In the units of ``h_v`` (means over its dimensions):

    - ``scale``: the posterior's std, the noise BC trains the action head under;
    - ``between``: the RMS distance between the mean ``loc`` of demonstrations that start with one
      task and of those that start with another (mean over pairs of first tasks), i.e. what the
      video says about the order's first task;
    - ``within``: the std of ``loc`` among demonstrations of one first task (what tells them apart);

    and the actions' squared error against the labels, acting on ``loc`` (``mse_mean``, as evaluated)
    and on ``draws`` samples ``loc + scale * eps`` (``mse_sampled``, as trained). A deterministic
    representation has ``scale`` 0 and equal errors. ``between`` at step 0 is small for a policy that
    does not read its video (every episode starts from one arm pose, the objects nearly at one place).
    """
    cfg = parts.config
    encoder, head = parts.encoder.module.eval(), parts.action_head.eval()
    sampler = split.sampler(1, spec=WindowSpec(window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames))
    first = split.episodes["tasks"][:, 0]  # [E]
    groups = first.unique()
    if len(groups) < 2:
        raise ValueError(f"bottleneck_noise needs demonstrations of at least two first tasks; the {split.name!r} split "
                         f"starts every order with task {int(groups[0])}")
    demos = torch.arange(len(first))
    noise = torch.Generator().manual_seed(seed)
    out: dict[int, dict[str, float]] = {}
    for t in steps:
        b = _windows_at(split, sampler, demos, t)
        loc, scale, state = _last_step(encoder, head, b)  # [E, D], [E, D], [E, hidden] or None
        label = b["action"][:, -1]  # [E, A]
        means = torch.stack([loc[first == g].mean(0) for g in groups])  # [G, D]
        pairs = torch.combinations(torch.arange(len(groups)))  # [P, 2]
        between = (means[pairs[:, 0]] - means[pairs[:, 1]]).pow(2).mean(-1).sqrt().mean()
        within = torch.cat([loc[first == g] - means[i] for i, g in enumerate(groups)]).pow(2).mean(0).sqrt().mean()
        sampled = [(head.act(loc + scale * torch.randn(loc.shape, generator=noise), state=state) - label).pow(2).mean()
                   for _ in range(draws)]
        out[int(t)] = {"scale": float(scale.mean()), "between": float(between), "within": float(within),
                       "mse_mean": float((head.act(loc, state=state) - label).pow(2).mean()),
                       "mse_sampled": float(torch.stack(sampled).mean()), "demos": len(demos)}
    return out


def probe(reps: dict[str, np.ndarray], target: str, seed: int = 0, features: str = "h",
          fit: dict[str, np.ndarray] | None = None) -> dict[str, float]:
    """Accuracy of a logistic-regression probe ``features -> target`` on held-out demonstrations.

    ``features="h"`` probes ``h_v``; ``"observation"`` probes the raw state, the
    reference for what ``h_v`` adds (the state already shows which objects moved).
    With ``fit`` (other demonstrations' :func:`representations`, e.g. of the training orders) the
    probe is fitted on all of ``fit`` and scored on all of ``reps``; else on half of ``reps``'
    demonstrations and scored on the other half. ``per_class``: the accuracy on the scored steps of each
    true class (e.g. each task, for ``target="current"``); ``read_as``: per true class, the share of its
    scored steps the probe assigns to each class (what a miss is read as).
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    if fit is None:
        episodes = np.unique(reps["episode"])
        rng = np.random.default_rng(seed)
        test_eps = rng.choice(episodes, size=max(1, len(episodes) // 2), replace=False)
        is_test = np.isin(reps["episode"], test_eps)
        fit_x, fit_y = reps[features][~is_test], reps[target][~is_test]
        x, y = reps[features][is_test], reps[target][is_test]
    else:
        fit_x, fit_y, x, y = fit[features], fit[target], reps[features], reps[target]
    tr, te = fit_y >= 0, y >= 0
    if tr.sum() == 0 or te.sum() == 0 or len(np.unique(fit_y[tr])) < 2:
        return {"accuracy": float("nan"), "majority": float("nan"), "n_test": int(te.sum())}
    scaler = StandardScaler().fit(fit_x[tr])
    clf = LogisticRegression(max_iter=2000).fit(scaler.transform(fit_x[tr]), fit_y[tr])
    predicted = clf.predict(scaler.transform(x[te]))  # [n_test]
    hit = predicted == y[te]
    majority = float(np.max(np.bincount(fit_y[tr])) / tr.sum())
    read_as = {int(c): {int(p): float((predicted[y[te] == c] == p).mean()) for p in np.unique(predicted[y[te] == c])}
               for c in np.unique(y[te])}
    per_class = {c: shares.get(c, 0.0) for c, shares in read_as.items()}
    return {"accuracy": float(hit.mean()), "majority": majority, "n_test": int(te.sum()), "per_class": per_class,
            "read_as": read_as}


def plot_trajectories(reps: dict[str, np.ndarray], task_names: list[str], path: str | Path, demos: int = 3) -> Path:
    """PCA of ``h_v`` over time, coloured by the true current task (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA

    z = PCA(n_components=2, random_state=0).fit_transform(reps["h"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = plt.cm.tab10(np.arange(len(task_names)))
    for e in np.unique(reps["episode"])[:demos]:
        sel = reps["episode"] == e
        axes[0].plot(z[sel, 0], z[sel, 1], color="0.8", lw=0.6, zorder=0)
        axes[0].scatter(z[sel, 0], z[sel, 1], c=colors[reps["current"][sel]], s=6, zorder=1)
        axes[1].scatter(reps["t"][sel], z[sel, 0], c=colors[reps["current"][sel]], s=4)
    for k, name in enumerate(task_names):
        axes[0].scatter([], [], color=colors[k], label=name)
    axes[0].legend(fontsize=8)
    axes[0].set(title="h_v (PCA), coloured by the current task", xlabel="PC1", ylabel="PC2")
    axes[1].set(title="PC1 of h_v over time", xlabel="step", ylabel="PC1")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def hv_diagnostics(parts, dataset, out_dir: str | Path, max_demos: int | None = 30) -> dict:
    """Probes and the PCA plot for the test split; writes ``hv_diagnostics.json`` and ``hv_pca.png``.

    Per target (current, next, previous task): ``accuracy`` (the probe fitted on half of ``max_demos``
    held-out demonstrations, scored on the other half), ``state_only_accuracy`` (the same from the state),
    ``fit_on_train_accuracy`` and ``state_fit_on_train_accuracy`` (fitted on ``max_demos`` demonstrations
    of the training orders, scored on the held-out ones), and ``majority``."""
    import json

    from wldm.envs.tasks import get_suite

    enc = parts.encoder.module.eval()
    cfg = parts.config
    reps, train = (representations(enc, split, window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames,
                                   max_demos=max_demos) for split in (dataset.test, dataset.train))
    result = {target: probe(reps, target) for target in ("current", "next", "previous")}
    for target in ("current", "next", "previous"):
        result[target]["state_only_accuracy"] = probe(reps, target, features="observation")["accuracy"]
        # as the action head must read h_v on a new order: fitted on the training orders
        result[target]["fit_on_train_accuracy"] = probe(reps, target, fit=train)["accuracy"]
        result[target]["state_fit_on_train_accuracy"] = probe(reps, target, features="observation", fit=train)["accuracy"]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_trajectories(reps, list(get_suite(dataset.suite).task_names), out / "hv_pca.png")
    (out / "hv_diagnostics.json").write_text(json.dumps(result, indent=2))
    return result
