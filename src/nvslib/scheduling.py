"""The order a book build launches its chapters in, and what they share: each chapter's slots (its own worker
processes), the launch order (:func:`launch_order`), when each would start (:func:`schedule`: chapters that share
work apart where another can run instead, :func:`sharing`) and the plan's lines
with the work that chapters share counted once (:func:`shared_once`). The costs themselves are :mod:`nvslib.plan`'s."""

from __future__ import annotations

from dataclasses import replace

from .plan import Line, html_line

SHARED_BASES = "(shared bases)"  # the build's first step: the bases several chapters need, on every slot


def chapter_seconds(lines: list[Line]) -> dict[str, float]:
    """The plan's estimate per chapter: the sum of its lines, its start included."""
    out: dict[str, float] = {}
    for line in lines:
        out[line.chapter] = out.get(line.chapter, 0.0) + line.seconds
    return out


def packed_seconds(lines: list[Line], slots: int) -> float:
    """Wall seconds of ``lines`` run ``slots`` at a time, each on the least loaded slot, longest first (the
    build's first step: its shared bases on every slot)."""
    loads = [0.0] * max(1, slots)
    for seconds in sorted((line.seconds for line in lines), reverse=True):
        loads[loads.index(min(loads))] += seconds
    return max(loads)


def slots_of(chapter: dict, jobs: int) -> int:
    """How many of the build's ``jobs`` slots a chapter holds: its own worker processes (``n_jobs``), else one."""
    return max(1, min(jobs, int(chapter.get("parameters", {}).get("n_jobs", 1) or 1)))


def launch_order(slots: dict[str, int], measured: dict[str, float], estimates: dict[str, float]) -> list[str]:
    """The order chapters start in (``slots``: each chapter's, :func:`slots_of`, in ``chapters.yml`` order).

    The chapters that hold several slots first (they start while every slot is free, so no core waits for
    one), then longest first: by the last build's measured seconds where a chapter has them, else by the plan's
    estimate (a first build: :func:`after_bases`). Ties keep ``chapters.yml`` order. The build starts
    each chapter in this order as soon as its slots are free, so with ``jobs`` slots the wall time approaches
    max(longest, total / jobs).
    """
    def seconds(name: str) -> float:
        return measured.get(name, estimates.get(name, 0.0))

    return sorted(slots, key=lambda name: (-slots[name], -seconds(name)))


def sharing(lines: list[Line]) -> dict[str, set[str]]:
    """Per chapter, the chapters it shares work with that the build does not compute before any chapter: a key of
    both chapters' lines' ``image_work`` or ``pair_work`` (a draw's views, their features, a scored block) that is not
    a :data:`SHARED_BASES` line's. Two such chapters side by side would both compute what they share, or the later
    one would find it half done (:func:`next_to_start` keeps them apart where it can)."""
    first = {key for line in lines if line.chapter == SHARED_BASES for key, _ in (*line.image_work, *line.pair_work)}
    users: dict = {}
    for line in lines:
        if line.chapter != SHARED_BASES:
            for key, count in (*line.image_work, *line.pair_work):
                if count > 0 and key not in first:
                    users.setdefault(key, set()).add(line.chapter)
    out = {line.chapter: set() for line in lines if line.chapter != SHARED_BASES}
    for chapters in users.values():
        for name in chapters:
            out[name] |= chapters - {name}
    return out


def next_to_start(queue: list[str], running, free: int, slots: dict[str, int],
                  shares: dict[str, set[str]] | None = None) -> str | None:
    """The chapter of ``queue`` (in launch order) to start now with ``free`` slots beside the ``running`` ones: the
    first that fits (one that needs more slots than are free fits only when nothing runs), passing over one that
    shares work with a running chapter (``shares``: :func:`sharing`) while a later one fits without; ``None`` when
    none fits. A slot never waits for a sharing chapter to finish: with nothing else to start, the first that fits
    starts."""
    fits = [name for name in queue if slots.get(name, 1) <= free or not running]
    apart = [name for name in fits if not (shares or {}).get(name, set()) & set(running)]
    return (apart or fits or [None])[0]


def schedule(order: list[str], seconds: dict[str, float], slots: dict[str, int], jobs: int,
             shares: dict[str, set[str]] | None = None) -> dict[str, float]:
    """When each chapter of ``order`` starts (seconds from the build's start) if each takes ``seconds`` and the
    build launches them as :func:`nvslib.book.build.run_chapters` does: in order, each as soon as its ``slots`` are
    free among ``jobs`` (one that needs more than are free waits, unless nothing runs), one that shares work with a
    running chapter after those that do not (:func:`next_to_start`)."""
    starts: dict[str, float] = {}
    queue, running, now = list(order), {}, 0.0  # running: name -> finish time
    while queue:
        free = jobs - sum(slots.get(n, 1) for n in running)
        while (name := next_to_start(queue, running, free, slots, shares)) is not None:
            starts[name], running[name] = now, now + seconds.get(name, 0.0)
            free -= slots.get(name, 1)
            queue.remove(name)
        if queue:
            now = min(running.values())
            running = {n: t for n, t in running.items() if t > now}
    return starts


def shared_once(lines: list[Line], order: list[str], starts: dict[str, float] | None = None) -> list[Line]:
    """``lines`` with the work that chapters share counted once: for the first chapter in ``order`` that computes it
    (chapters not in ``order`` after the others, in their own order). A piece of work is a key of a line's
    ``image_work`` (a base's features, a draw's views or their features: a later chapter needing more of a draw,
    a larger k, does the rest) or ``pair_work`` (a scored block, read back whole from the cache).

    With ``starts`` (:func:`schedule`), a chapter shares only the work of chapters that started before it: two
    chapters launched together both compute what they have in common (neither finds it in the cache yet)."""
    rank = {name: i for i, name in enumerate(order)}
    position = {id(line): i for i, line in enumerate(lines)}
    start_of = lambda line: (starts or {}).get(line.chapter, float(rank.get(line.chapter, len(rank))))
    images_done: dict = {}  # key -> [(start, count, chapter)] of the chapters that computed it
    pairs_done: dict = {}
    out = list(lines)
    for line in sorted(lines, key=lambda l: (start_of(l), rank.get(l.chapter, len(rank)), position[id(l)])):
        start = start_of(line)
        earlier = lambda done, start=start, own=line.chapter: [c for s, c, chapter in done if s < start or chapter == own]
        shared_images = shared_pairs = 0
        for key, count in line.image_work:
            done = max(earlier(images_done.get(key, [])), default=0)
            shared_images += min(done, count)
            images_done.setdefault(key, []).append((start, count, line.chapter))
        for key, count in line.pair_work:
            if earlier(pairs_done.get(key, [])):
                shared_pairs += count
            pairs_done.setdefault(key, []).append((start, count, line.chapter))
        out[position[id(line)]] = replace(line, shared_images=min(shared_images, line.images - line.cached),
                                          shared_pairs=min(shared_pairs, line.pairs))
    return out


def shared_bases(lines: list[Line]) -> list[Line]:
    """One line per base (a dataset's features and matrix under one descriptor configuration) that two or more
    chapters need and the cache does not hold: the build computes them first, on all its slots
    (:func:`nvslib.book.inputs.compute_shared_bases`), so that no two chapters compute one side by side."""
    users: dict = {}
    for line in lines:
        for key, count in line.image_work:
            if key[0] == "base" and count > 0:
                users.setdefault(key, []).append(line)
    out = []
    for key, using in users.items():
        if len({line.chapter for line in using}) < 2:
            continue
        first = using[0]
        images = max(count for line in using for k, count in line.image_work if k == key)
        pairs = max((count for line in using for k, count in line.pair_work if k == key), default=0)
        spp = max((line.seconds_per_pair for line in using if any(k == key for k, _ in line.pair_work)), default=0.0)
        out.append(Line(SHARED_BASES, key[1], first.descriptor, images, 0, first.seconds_per_image, pairs, spp,
                        image_work=((key, images),), pair_work=((key, pairs),) if pairs else ()))
    return out


def after_bases(lines: list[Line]) -> dict[str, float]:
    """Each chapter's estimate were it the only chapter after the build's first step (its :data:`SHARED_BASES`
    lines, computed before any chapter): what orders a first build's chapters longest first. A chapter whose
    work is all a shared base (a figure drawn from the base matrices) is short, whatever its images."""
    bases = [line for line in lines if line.chapter == SHARED_BASES]
    out = {}
    for name in dict.fromkeys(line.chapter for line in lines if line.chapter != SHARED_BASES):
        own = [line for line in lines if line.chapter == name]
        out[name] = chapter_seconds(shared_once(bases + own, [SHARED_BASES, name])[len(bases):])[name]
    return out


def wall_seconds(lines: list[Line], jobs: int) -> float:
    """The build's wall seconds by the plan, its steps one after the other as the build runs them: the shared bases
    packed on ``jobs`` slots (:func:`packed_seconds`), the chapters launched longest first, each as soon
    as its slots are free (a chapter with its own worker processes holds that many: :func:`schedule`) until the last
    one ends, then Jupyter Book's build. Not total / jobs: a chapter on two processes holds both slots. What the
    ``auto`` profile holds to its budget."""
    steps = (SHARED_BASES, html_line(0).chapter)
    chapters = chapter_seconds([line for line in lines if line.chapter not in steps])
    slots: dict[str, int] = {}
    for line in lines:
        if line.chapter in chapters:
            slots[line.chapter] = max(slots.get(line.chapter, 1), min(max(jobs, 1), line.processes))
    starts = schedule(launch_order(slots, {}, chapters), chapters, slots, max(jobs, 1), sharing(lines))
    last_end = max((starts[name] + chapters[name] for name in chapters), default=0.0)
    return (packed_seconds([line for line in lines if line.chapter == SHARED_BASES], jobs) + last_end
            + sum(line.seconds for line in lines if line.chapter == steps[1]))
