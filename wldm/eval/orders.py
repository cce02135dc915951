"""What episodes did after their first task: the demanded second task, another one, or nothing more.

A policy can read its video for the first task and then carry on as its training orders
usually do. The ``completed`` column of an evaluation's episodes (the tasks in the order the
episode completed them, :func:`wldm.eval.evaluate.completion_order`) tells the two apart.
"""

from __future__ import annotations

from collections import Counter


def second_task_choices(episodes: list[dict]) -> dict:
    """Over ``episodes`` (dicts with ``combo`` and ``completed``, as in ``results.json``), those whose
    first completed task is the demanded first, split by what they completed next.

    Returns ``{"episodes", "first_done", "right_second", "other_second", "nothing_more", "pairs"}``;
    ``pairs`` counts ``"<demanded first two> -> <completed first two>"`` (e.g. ``"MB -> MK"``) over the
    episodes that completed a second task.
    """
    counts = Counter()
    pairs = Counter()
    for e in episodes:
        if "completed" not in e or "combo" not in e:
            raise KeyError(f"an episode needs 'combo' and 'completed' (results.json since completion orders "
                           f"were recorded), got keys {sorted(e)}")
        demanded, done = e["combo"], e["completed"]
        if not done or done[0] != demanded[0]:
            continue
        counts["first_done"] += 1
        if len(done) < 2:
            counts["nothing_more"] += 1
            continue
        counts["right_second" if done[1] == demanded[1] else "other_second"] += 1
        pairs[f"{demanded[:2]} -> {done[:2]}"] += 1
    return {"episodes": len(episodes), **{k: counts[k] for k in ("first_done", "right_second", "other_second",
                                                                 "nothing_more")},
            "pairs": dict(pairs.most_common())}
