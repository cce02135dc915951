"""What episodes did with the order: per demanded first task, and after it (the demanded second task, another one, or nothing more).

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


def by_first_task(episodes: list[dict]) -> dict[str, dict]:
    """Over ``episodes`` (dicts with ``combo``, ``completed`` and ``ordered``, as in ``results.json``),
    grouped by the demanded first task (a letter, in order of appearance): ``{"episodes", "ordered"
    (mean ordered count), "first_done" (share whose first completed task is the demanded first)}``.

    One first task a policy never starts shows here as ``first_done`` 0, where the Avg over
    combinations only shows a low score.
    """
    groups: dict[str, list[dict]] = {}
    for e in episodes:
        missing = {"combo", "completed", "ordered"} - set(e)
        if missing:
            raise KeyError(f"an episode needs 'combo', 'completed' and 'ordered', got keys {sorted(e)}")
        groups.setdefault(e["combo"][0], []).append(e)
    return {letter: {"episodes": len(g), "ordered": sum(e["ordered"] for e in g) / len(g),
                     "first_done": sum(bool(e["completed"]) and e["completed"][0] == letter for e in g) / len(g)}
            for letter, g in groups.items()}


def done_in_turn(demanded: str, completed: str) -> int:
    """How many of the demanded tasks an episode did each in its turn: the longest prefix of ``demanded`` that
    its completions of demanded tasks begin with. Tasks outside the demanded ones (Kitchen's ``completed``
    records them) are passed over, as the ordered success count passes over them; a demanded task done
    before its turn ends the chain there, where the ordered count may go on (``"DB"`` against ``"BDOW"``:
    0 here, 1 ordered), so this is at most the episode's ordered count and equals it when the demanded tasks
    it did came in the demanded order."""
    count = 0
    for task in completed:
        if task not in demanded:
            continue
        if count == len(demanded) or task != demanded[count]:
            break
        count += 1
    return count


def _turns(e: dict) -> tuple[str, int]:
    """An episode's demanded order and how many of its tasks it did in turn (:func:`done_in_turn`)."""
    if "completed" not in e or "combo" not in e:
        raise KeyError(f"an episode needs 'combo' and 'completed', got keys {sorted(e)}")
    return e["combo"], done_in_turn(e["combo"], e["completed"])


def by_task_in_order(episodes: list[dict]) -> dict[str, dict]:
    """Per task letter, how often an episode that had done the demanded tasks before it in order then did
    it: ``{"attempts", "done", "rate"}`` over ``episodes`` (dicts with ``combo`` and ``completed``, as in
    ``results.json``), in order of first appearance. A task's turn comes once the demanded ones before it
    are done in order, and it is done if the next demanded task the episode completes is it
    (:func:`done_in_turn`).

    A task that is never done once its turn comes (``done`` 0 of many ``attempts``) shows here, where the
    ordered count only shows where chains end."""
    counts: dict[str, list[int]] = {}
    for e in episodes:
        demanded, in_turn = _turns(e)
        for k, letter in enumerate(demanded[: in_turn + 1]):
            tally = counts.setdefault(letter, [0, 0])
            tally[0] += 1
            tally[1] += k < in_turn
    return {letter: {"attempts": a, "done": d, "rate": d / a} for letter, (a, d) in counts.items()}


def missed_turns(episodes: list[dict]) -> dict[str, dict]:
    """Per task letter, the turns it was not done in (:func:`by_task_in_order`), by what the episode completed
    next instead: ``{"missed", "other_demanded"`` (a demanded task out of its turn: the policy chose another
    task of the video), ``"outside"`` (a task outside the demanded ones, Kitchen only), ``"nothing"`` (no
    further completion: the policy did not finish what it was doing, or did nothing)``}``, over
    ``episodes`` (dicts with ``combo`` and ``completed``), in order of first appearance.

    It tells a policy that picks the wrong task apart from one that fails at the right one, where the
    turn counts show only that the chain ended."""
    counts: dict[str, Counter] = {}
    for e in episodes:
        demanded, in_turn = _turns(e)
        if in_turn == len(demanded):
            continue
        done = e["completed"]
        # the completions after the chain's last task done in turn (every one, if none was)
        after = done[done.index(demanded[in_turn - 1]) + 1:] if in_turn else done
        tally = counts.setdefault(demanded[in_turn], Counter())
        tally["missed"] += 1
        tally["nothing" if not after else "other_demanded" if after[0] in demanded else "outside"] += 1
    return {letter: {k: c[k] for k in ("missed", "other_demanded", "outside", "nothing")}
            for letter, c in counts.items()}


def first_completion_position(episodes: list[dict]) -> dict[str, dict[str, float]]:
    """Per demanded first task, where in the demanded order the episode's *first completed* task stands:
    ``{letter: {"1": share, "2": share, ..., "none": share, "episodes": n}}`` over ``episodes`` (dicts with
    ``combo`` and ``completed``), grouped by the demanded first task in order of appearance.

    A policy that skips the video's first task and starts on its second shows as a large ``"2"``; one that
    starts on the first as ``"1"``; ``"none"`` counts episodes that completed nothing.
    """
    groups: dict[str, Counter] = {}
    for e in episodes:
        if "completed" not in e or "combo" not in e:
            raise KeyError(f"an episode needs 'combo' and 'completed', got keys {sorted(e)}")
        demanded, done = e["combo"], e["completed"]
        where = "none" if not done else str(demanded.index(done[0]) + 1) if done[0] in demanded else "other"
        groups.setdefault(demanded[0], Counter())[where] += 1
    keys = [str(k) for k in range(1, max((len(e["combo"]) for e in episodes), default=0) + 1)] + ["none"]
    out = {}
    for letter, counts in groups.items():
        n = sum(counts.values())
        out[letter] = {k: counts[k] / n for k in keys} | ({"other": counts["other"] / n} if counts["other"] else {})
        out[letter]["episodes"] = n
    return out


def by_prefix(episodes: list[dict]) -> dict[str, dict]:
    """Per demanded prefix (the tasks of an order up to the one whose turn it is: ``"B"``, ``"BD"``,
    ``"BDO"``, ...), how often an episode that had done the tasks before it in order then did its last:
    ``{"attempts", "done", "rate"}`` over ``episodes`` (dicts with ``combo`` and ``completed``), in order
    of first appearance; turns as in :func:`by_task_in_order`.

    A held-out order's prefixes that begin no training order are the steps where the video, not the
    training orders, must say what comes next; :func:`novel_prefixes` splits them from the others."""
    counts: dict[str, list[int]] = {}
    for e in episodes:
        demanded, in_turn = _turns(e)
        for k in range(min(in_turn + 1, len(demanded))):
            tally = counts.setdefault(demanded[: k + 1], [0, 0])
            tally[0] += 1
            tally[1] += k < in_turn
    return {prefix: {"attempts": a, "done": d, "rate": d / a} for prefix, (a, d) in counts.items()}


def begins_one_of(prefix: str, orders: list[str]) -> bool:
    """Whether some order of ``orders`` begins with ``prefix`` (a *seen* prefix of :func:`novel_prefixes`)."""
    return any(order.startswith(prefix) for order in orders)


def novel_prefixes(prefixes: dict[str, dict], seen_orders: list[str]) -> dict[str, dict]:
    """:func:`by_prefix`'s counts pooled into ``"seen"`` (prefixes that begin one of ``seen_orders``, e.g. the
    training orders) and ``"novel"`` (prefixes that begin none of them): ``{"attempts", "done", "rate"}``
    each (``rate`` ``None`` without attempts)."""
    pooled = {"seen": [0, 0], "novel": [0, 0]}
    for prefix, tally in prefixes.items():
        kind = "seen" if begins_one_of(prefix, seen_orders) else "novel"
        pooled[kind][0] += tally["attempts"]
        pooled[kind][1] += tally["done"]
    return {kind: {"attempts": a, "done": d, "rate": d / a if a else None} for kind, (a, d) in pooled.items()}


def whole_orders(episodes: list[dict], seen_orders: list[str]) -> dict[str, dict]:
    """Per demanded order, the episodes that completed every task of it (in any order, ``"complete"``), in
    the demanded order (``"demanded"``), and in one of ``seen_orders`` (e.g. the training orders) other than
    the demanded one (``"other_seen"``), with ``"episodes"``; in order of appearance. Tasks outside the
    demanded ones (which Kitchen's ``completed`` records too) are left out of the order an episode did.

    A policy that recalls a whole training order when shown a new one shows here, where the ordered count
    only shows a chain that broke and the set count a policy that did everything."""
    counts: dict[str, dict[str, int]] = {}
    for e in episodes:
        if "completed" not in e or "combo" not in e:
            raise KeyError(f"an episode needs 'combo' and 'completed', got keys {sorted(e)}")
        demanded = e["combo"]
        done = "".join(task for task in e["completed"] if task in demanded)
        tally = counts.setdefault(demanded, {"episodes": 0, "complete": 0, "demanded": 0, "other_seen": 0})
        tally["episodes"] += 1
        tally["complete"] += sorted(done) == sorted(demanded)
        tally["demanded"] += done == demanded
        tally["other_seen"] += done != demanded and done in seen_orders
    return counts
