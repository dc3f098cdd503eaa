"""The build plan: each study states its work (:mod:`nvslib.work`) and the plan times it (:mod:`nvslib.plan`), shares
it between chapters (:mod:`nvslib.scheduling`) and calibrates it (:mod:`nvslib.calibration`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO

from nvslib import descriptors


def test_the_plan_counts_views_pairs_and_chapter_starts():
    from nvslib import plan, scheduling

    start = lambda chapter: plan.Line(chapter, "-", plan.CHAPTER_START, 1, 0, 3.5, serial=True, processes=4)
    lines = [start("a"), plan.Line("a", "corridor", "sad", 100, 40, 0.5, pairs=1000, seconds_per_pair=0.01),
             plan.Line("a", "corridor", "hog", 10, 0, 1.0), start("b"), plan.Line("b", "corridor", "sad", 0, 0, 0.5)]
    assert lines[1].seconds == 60 * 0.5 + 10 and lines[0].seconds == 3.5  # a start is the chapter's own process's
    assert plan.total_seconds(lines) == 30 + 10 + 10 + 2 * 3.5
    assert scheduling.chapter_seconds(lines) == {"a": 3.5 + 40 + 10, "b": 3.5}
    text = plan.format_plan(lines, 2)
    assert "pairs to score" in text and "at most 110 images to describe" in text  # a start is no image


def test_the_extra_views_plan_counts_the_images_and_pairs_the_study_computes(corridor):
    """On a real dataset: the kept half's views, one duplicate's file per place (far places are the base's own
    images), every image scored on its own against the kept queries; counted as the study computes them."""
    from nvslib import augment, descriptors
    from nvslib.augment.study import real_dataset_work
    from nvslib.features import describe_paths

    work = {"images": 0, "pairs": 0}

    class Counting(descriptors.get("sad").__class__):
        def describe(self, images):
            work["images"] += len(images)
            return super().describe(images)

        def query_scorer(self, query_features):
            score = super().query_scorer(query_features)

            def counted(reference_features):
                work["pairs"] += len(reference_features) * len(query_features)
                return score(reference_features)

            return counted

    describe_paths(Counting(), [*corridor.reference_paths, *corridor.query_paths], progress=False)  # the shared base
    views, sad = real_dataset_work(corridor, [Counting()], [], per_place=2, seeds=[0, 1])
    work.update(images=0, pairs=0)
    augment.real_dataset_changes([corridor], [Counting()], [], per_place=2, seeds=[0, 1])
    assert (views.label, sad.label) == ("(views: warp)", "sad")
    assert views.count == 56 * 2 * 2  # 56 places kept
    assert (sad.count - sad.cached, sad.pairs) == (work["images"], work["pairs"])


def test_work_that_chapters_share_is_counted_once_for_the_chapter_that_starts_first():
    """A dataset's base features and matrix and a draw's views are the caches' (:mod:`nvslib.features`,
    :func:`nvslib.experiment.pairwise_scores`, :mod:`nvslib.views`): the plan counts them for the first chapter in
    launch order, a larger draw's extra views for the chapter that needs them, and both chapters when they start
    together (neither finds the other's work in the cache)."""
    from nvslib import plan, scheduling

    base, draw = ("base", "corridor", "h"), ("features", "corridor", "warp", "w", "h", "query", "medium", 0)
    line = lambda chapter, k: plan.Line(chapter, "corridor", "sad", 222 + k, 0, 1.0, pairs=1000 + 10 * k, seconds_per_pair=0.01,
                                        image_work=((base, 222), (draw, k)), pair_work=((base, 1000), (draw + (k,), 10 * k)))
    start = lambda chapter: plan.Line(chapter, "-", plan.CHAPTER_START, 1, 0, 3.0, serial=True)
    lines = [start("small"), line("small", 10), start("large"), line("large", 100)]
    alone = scheduling.after_bases(lines)  # no shared bases: each chapter's own work
    assert alone == {"small": 3 + 232 + 11, "large": 3 + 322 + 20}
    figure = plan.Line("figure", "corridor", "sad", 222, 0, 1.0, pairs=1000, seconds_per_pair=0.01,
                       image_work=((base, 222),), pair_work=((base, 1000),))  # draws from the base alone
    with_bases = scheduling.shared_bases([start("figure"), figure, *lines]) + [start("figure"), figure, *lines]
    after = scheduling.after_bases(with_bases)  # the base is the build's first step: the figure is short
    assert after == {"figure": 3.0, "small": 3 + 10 + 1, "large": 3 + 100 + 10}
    assert scheduling.launch_order({"figure": 1, "small": 1, "large": 1}, {}, after) == ["large", "small", "figure"]
    order = scheduling.launch_order({"small": 1, "large": 1}, {}, alone)
    assert order == ["large", "small"]
    shared = scheduling.shared_once(lines, order)
    assert (shared[1].shared_images, shared[1].shared_pairs) == (222 + 10, 1000)  # its draw is the start of large's
    assert (shared[3].shared_images, shared[3].shared_pairs) == (0, 0)
    assert scheduling.chapter_seconds(shared) == {"small": 3 + 0 + 1, "large": 3 + 322 + 20}
    starts = scheduling.schedule(order, scheduling.chapter_seconds(shared), {"small": 1, "large": 1}, 2)
    assert starts == {"large": 0.0, "small": 0.0}  # two slots: launched together
    assert scheduling.shared_once(lines, order, starts) == lines  # ... so each computes its own
    assert scheduling.schedule(order, {"large": 345.0, "small": 4.0}, {"large": 1, "small": 1}, 1) == {"large": 0.0, "small": 345.0}
    assert scheduling.schedule(["wide", "a", "b"], {"wide": 5.0, "a": 2.0, "b": 1.0}, {"wide": 2, "a": 1, "b": 1}, 2) == {
        "wide": 0.0, "a": 5.0, "b": 5.0}


def test_a_chapter_that_shares_work_with_a_running_one_waits_while_another_can_start():
    """Two chapters that share a draw's work (not a base the build computes first) are kept apart: while one runs,
    a later chapter in launch order starts in the other's place; with nothing else to start, a slot does not wait."""
    from nvslib import plan, scheduling

    base = ("base", "corridor", "h")
    draw = lambda seed: ("features", "corridor", "warp", "w", "h", "query", "medium", seed)
    line = lambda chapter, seed: plan.Line(chapter, "corridor", "sad", 232, 0, 1.0,
                                           image_work=((base, 222),) + (((draw(seed), 10),) if seed is not None else ()))
    lines = [line("grid", 1), line("uncertainty", 0), line("controls", 0), line("wide", None)]
    lines = scheduling.shared_bases(lines) + lines  # the base: every chapter's, computed first, shared by none
    assert scheduling.sharing(lines) == {"grid": set(), "uncertainty": {"controls"}, "controls": {"uncertainty"}, "wide": set()}
    order, slots = ["grid", "uncertainty", "controls", "wide"], dict.fromkeys(["grid", "uncertainty", "controls", "wide"], 1)
    seconds = {"grid": 50.0, "uncertainty": 200.0, "controls": 30.0, "wide": 40.0}
    assert scheduling.schedule(order, seconds, slots, 2) == {"grid": 0.0, "uncertainty": 0.0, "controls": 50.0, "wide": 80.0}
    apart = scheduling.schedule(order, seconds, slots, 2, scheduling.sharing(lines))
    assert apart == {"grid": 0.0, "uncertainty": 0.0, "wide": 50.0, "controls": 90.0}  # no slot idles for it
    assert scheduling.next_to_start(["controls", "wide"], ["uncertainty"], 1, slots, scheduling.sharing(lines)) == "wide"
    assert scheduling.next_to_start(["controls"], ["uncertainty"], 1, slots, scheduling.sharing(lines)) == "controls"


def test_a_base_two_chapters_need_is_computed_first_once_and_read_back_by_both(corridor):
    """The build's first step computes each base that several chapters need (features and matrix, into the
    caches) before any chapter; the plan counts it there and as shared in both chapters."""
    from nvslib import descriptors, experiment, plan, scheduling
    from nvslib.book.inputs import compute_shared_bases
    from nvslib.features import feature_cache

    sad = descriptors.get("sad").bind(corridor)
    key = ("base", "corridor", sad.config_hash)
    n = corridor.n_reference + corridor.n_query
    line = lambda chapter: plan.Line(chapter, "corridor", "sad", n, 0, 0.01, pairs=corridor.n_reference * corridor.n_query,
                                     seconds_per_pair=1e-6, image_work=((key, n),),
                                     pair_work=((key, corridor.n_reference * corridor.n_query),))
    lines = [line("a"), line("b"), plan.Line("c", "corridor", "hog", n, 0, 0.01, image_work=((("base", "corridor", "h"), n),))]
    (first,) = scheduling.shared_bases(lines)  # hog's base is one chapter's: not shared
    assert (first.chapter, first.dataset, first.descriptor, first.images) == (scheduling.SHARED_BASES, "corridor", "sad", n)
    counted = scheduling.shared_once([first, *lines], [scheduling.SHARED_BASES, "a", "b", "c"])
    assert [l.seconds == 0 for l in counted[1:3]] == [True, True] and counted[0].seconds > 0
    assert compute_shared_bases([first, *lines], 1) > 0
    store = feature_cache(sad)
    from nvslib.cache import file_hash

    assert all(store.get(file_hash(p)) is not None for p in [*corridor.reference_paths, *corridor.query_paths])
    S, _, _ = experiment.base_similarity(corridor, sad, progress=False)
    assert S.shape == (corridor.n_reference, corridor.n_query)
    assert compute_shared_bases(lines, 1) == 0.0  # no shared-bases line: nothing to do


def test_the_build_says_what_is_left_by_the_plan_scaled_by_the_chapters_so_far():
    from nvslib import plan, scheduling

    start = lambda chapter: plan.Line(chapter, "-", plan.CHAPTER_START, 1, 0, 3.0, serial=True)
    lines = [start("a"), plan.Line("a", "corridor", "sad", 100, 0, 0.5), start("b"), plan.Line("b", "corridor", "sad", 0, 0, 0.5),
             start("c"), plan.Line("c", "corridor", "sad", 200, 0, 0.5)]
    estimates = scheduling.chapter_seconds(lines)
    assert estimates == {"a": 53.0, "b": 3.0, "c": 103.0}
    assert plan.time_left(estimates, {}, 2).startswith("3 chapter(s) left, about 1 min on 2 at a time (the plan x 1.00")
    # chapter a took twice its estimate: b and c are expected to as well, on 2 at a time
    line = plan.time_left(estimates, {"a": 106.0}, 2)
    assert line.startswith("2 chapter(s) left, about 2 min on 2 at a time (the plan x 2.00"), line
    assert plan.time_left(estimates, {"a": 1.0, "b": 1.0, "c": 1.0}, 2) == "no chapter left"
    table = plan.against_measured(estimates, {"a": 106.0, "b": 3.0}).splitlines()
    assert table[0].split() == ["plan", "(s)", "measured", "(s)", "x", "plan"] and table[1].split() == ["chapter"]
    assert table[2].split() == ["a", "53.0", "106.0", "2.00"] and table[3].split() == ["b", "3.0", "3.0", "1.00"]
    assert table[4].split() == ["(all)", "56.0", "109.0", "1.95"]
    steps = plan.against_measured({"(shared bases)": 132.0}, {"(shared bases)": 154.0}, total=False).splitlines()
    assert steps[1].split() == ["step"] and steps[2].split() == ["(shared", "bases)", "132.0", "154.0", "1.17"]
    assert len(steps) == 3  # no total row
    # the shared bases on 2 processes: the longest on one, the next two on the other
    bases = [plan.Line("(shared bases)", "corridor", d, n, 0, 1.0) for d, n in (("a", 90), ("b", 50), ("c", 30))]
    assert scheduling.packed_seconds(bases, 2) == 90.0 and scheduling.packed_seconds(bases, 1) == 170.0
    # the wall: the bases (90 s on 2 slots), then a chapter on its 2 processes (100 s) holding both slots, then
    # 40 s and 30 s side by side (each + its 3 s start), then Jupyter Book (4 pages)
    chapters = [start("pool"), plan.Line("pool", "d", "x", 200, 0, 1.0, processes=2), start("b"),
                plan.Line("b", "d", "x", 40, 0, 1.0), start("c"), plan.Line("c", "d", "x", 30, 0, 1.0), plan.html_line(4)]
    expected = 90.0 + (100.0 + 3.0) + (40.0 + 3.0) + 4 * plan.JUPYTER_BOOK_S_PER_PAGE
    assert scheduling.wall_seconds([*bases, *chapters], 2) == pytest.approx(expected)
    assert scheduling.wall_seconds([*bases, *chapters], 2) > plan.total_seconds([*bases, *chapters]) / 2  # not total / jobs
    # the summary counts what is described and what is made; read-backs are work, not images to describe
    text = plan.format_plan([plan.Line("a", "d", "sad", 10, 2, 1.0), plan.Line("a", "d", "(views: warp)", 5, 0, 1.0),
                             plan.Line("a", "d", "(features read back)", 100, 0, 0.001)], 1)
    assert "at most 10 images to describe (2 of them cached, 0 described by an earlier chapter), 5 views to make" in text
    assert "wall time" not in text and "; 2 min of wall time on 1 chapters" in plan.format_plan([plan.Line("a", "d", "sad", 10, 2, 1.0)], 1, 120.0)



def test_the_plan_counts_the_extra_views_chapters_street_part(monkeypatch):
    from types import SimpleNamespace

    from nvslib import calibration, grid_work, plan
    from nvslib.augment import study

    for name in ("seconds_per_view", "seconds_per_image", "seconds_per_row_pair"):
        monkeypatch.setattr(calibration, name, lambda *a, **k: 1.0)
    monkeypatch.setattr(calibration, "seconds_per_exact_view", lambda use: {"moved": 2.0, "traverse": 3.0}[use])
    monkeypatch.setattr(calibration, "seconds_per_view_check", lambda ds: 0.5)
    monkeypatch.setattr(calibration, "seconds_per_feature_read", lambda d, shape: 0.25)
    monkeypatch.setattr(grid_work, "cached_count", lambda d, paths: 0)
    monkeypatch.setattr(study, "far_places_drawn", lambda ds, spec, seeds: [set(range(40)), set(range(30, 80))])
    street = SimpleNamespace(n_reference=200, reference_paths=[f"{i}.png" for i in range(200)],
                             reference_image=lambda i: np.zeros((120, 160, 3), np.uint8))
    street.subset = lambda references, queries: street
    sad = SimpleNamespace(name="sad", bind=lambda ds: "sad configured")
    works = study.street_work(street, [0.0, 1.0, 2.0], 50, [sad], per_place=2, seeds=[0, 1])
    warp, exact, traversed, looked_up, described, read = (plan.line_of("extra views", w) for w in works)
    views = 50 * 2 * 2  # per arm
    assert (warp.images, warp.seconds) == (2 * views, 2 * views)  # prior and true depth
    traverses = 3 * 50  # 50 places are not the registered dataset's 200: every query traverse is the chapter's own
    assert (exact.images, exact.seconds) == (views, 2 * views)  # the oracle's views, timed as moved cameras
    assert (traversed.images, traversed.seconds) == (traverses, 3 * traverses)  # images and depth, timed as traverses
    controls = 50 + 80  # a duplicate's file per place; the far places the two seeds draw
    assert described.descriptor == "sad" and described.images == 50 + 3 * 50 + 3 * views + controls  # hog: not usable
    # per traverse: the references once; per seed two synthetic arms' and the oracle's views and the far places that
    # seed draws; a duplicate per place once (every seed's duplicates are the same contents: one cached block)
    assert described.pairs == 3 * 50 * (50 + 3 * views + 50 + 40 + 50)
    # each offset looks every synthesised arm's and control's view up twice, in the chapter's own process
    assert looked_up.serial and looked_up.images == 2 * 3 * (2 + 2) * views and looked_up.seconds == 0.5 * looked_up.images
    assert replace(looked_up, processes=2).seconds == looked_up.seconds
    assert replace(described, processes=2).seconds == described.seconds / 2
    # per offset every (arm, seed) reads its 50 queries and its images back (5 arms: 2 synthetic, the oracle, 2
    # controls), the base its references and queries; less what was described there and then
    assert read.descriptor == "(features read back)" and read.images == 3 * (5 * 2 * 50 + 5 * views + 2 * 50) - described.images
    assert read.seconds == 0.25 * read.images


def test_every_chapter_of_every_profile_has_a_plan_line_and_jupyter_book_its_own(monkeypatch, corridor, town):
    """No chapter is left out of the plan (one that describes nothing shows its start), the fidelity chapter counts
    its exact renders, views and descriptors, and the HTML build is a line of its own."""
    from nvslib import calibration, fidelity, plan, scheduling
    from nvslib.book import build, inputs
    from nvslib.book.inputs import plan_lines
    from nvslib.book.profiles import chapters_of

    for name in ("seconds_per_view", "seconds_per_image", "seconds_per_row_pair"):
        monkeypatch.setattr(calibration, name, lambda *a, **k: 1.0)
    monkeypatch.setattr(calibration, "seconds_per_exact_view", lambda use: 2.0)
    monkeypatch.setattr(calibration, "seconds_per_view_check", lambda ds: 1e-4)
    monkeypatch.setattr(fidelity, "fixed_studies_seconds", lambda descriptors, angles: 5.0)
    monkeypatch.setattr(calibration, "seconds_per_figure_panel", lambda: 0.1)
    calls = []
    monkeypatch.setattr(inputs, "seconds_of_chapter_start", lambda side_by_side: calls.append(side_by_side) or 7.0)
    spec = build.book_root() / "book" / "chapters.yml"
    for profile in ("quick", "paper"):
        chapters = chapters_of(spec, None, profile)
        lines = plan_lines(chapters, 2)
        assert {c["name"] for c in chapters} == {line.chapter for line in lines} - {scheduling.SHARED_BASES}, profile
        assert any(line.chapter == scheduling.SHARED_BASES for line in lines), profile  # Corridor's base, several chapters
    starts = [line for line in lines if line.descriptor == plan.CHAPTER_START]
    assert sorted(line.chapter for line in starts) == sorted(c["name"] for c in chapters)  # each chapter once
    assert {line.seconds for line in starts} == {7.0}  # the calibrated start, not divided over a chapter's processes
    assert calls == [2, 2]  # calibrated with the chapters that start side by side (both profiles)
    baseline = [line for line in lines if line.chapter == "baseline" and line.descriptor != plan.CHAPTER_START]
    assert [line.images for line in baseline[1::2]] == [line.images for line in baseline[::2]]
    assert {line.descriptor for line in baseline[1::2]} == {"(features read back)"}
    drawn = {line.chapter for line in lines if line.descriptor == "(figures)" and line.images > 0}
    assert drawn == {c["name"] for c in chapters if c.get("figures")}, drawn  # Corridor and the town present
    studied = [line for line in lines if line.chapter == "fidelity" and line.descriptor not in ("(figures)", plan.CHAPTER_START)]
    p = next(c for c in chapters if c["name"] == "fidelity")["parameters"]
    viewpoints = 2 * len(p["angles"])
    assert studied[0].descriptor == "(views: exact)" and studied[0].images == len(p["positions"]) * (1 + viewpoints * fidelity.RENDERED_PIVOTS)
    assert studied[1].descriptor == "(views: warp)" and studied[1].images % (len(p["positions"]) * viewpoints) == 0
    assert [line.descriptor for line in studied[2:-1]] == p["descriptors_used"]
    assert studied[-1].descriptor == "(ground, stereo, edge studies)" and studied[-1].seconds == 5.0
    guide_and_api = len([*(REPO / "book" / "guide").glob("*.md"), *(REPO / "book" / "api").glob("*.md")])
    assert plan.toc_pages(build.book_root() / "_toc.yml") == 1 + len({c["output"] for c in build.chapters_of(spec)}) + guide_and_api
    assert "Jupyter Book's build included" in plan.format_plan([*lines, plan.html_line(3)], 2)


def test_a_calibration_is_the_median_of_timed_calls_after_an_untimed_one_and_times_every_tiled_row(monkeypatch):
    """One timed call of a few milliseconds is at the machine's mercy (a block's first BLAS call took 4x the next
    ones here): the calibration takes the median of up to five after a warm-up, and the row calibration scores
    every tiled row (the study scores each distinct image once, which would time three rows for 24)."""
    from nvslib import calibration
    from nvslib.errors import ConfigError
    from nvslib.scoring import score_each_row, score_rows

    clock, durations = [0.0], iter([7.0, 5.0, 1.0, 2.0, 100.0, 3.0, 9.0])
    monkeypatch.setattr(calibration.time, "perf_counter", lambda: clock[0])
    advance = lambda: clock.__setitem__(0, clock[0] + next(durations))
    assert calibration._median_call(advance, budget_s=1000.0) == 3.0  # 7 untimed; the median of 5, 1, 2, 100, 3
    durations = iter([7.0, 5.0])
    assert calibration._median_call(advance) == 5.0  # one call past the budget is enough
    monkeypatch.undo()

    scored = []

    class Counting:
        def query_scorer(self, queries):
            return lambda rows: scored.append(len(rows)) or rows @ queries.T

    features = np.tile(np.eye(3), (2, 1))  # three distinct rows, each twice
    queries = np.arange(6.0).reshape(2, 3)
    assert np.array_equal(score_each_row(Counting(), features, queries), score_rows(Counting(), features, queries))
    assert len(scored) == 6 + 3  # every row, then each distinct one once
    with pytest.raises(ConfigError, match="use must be one of moved, traverse, orbit"):
        calibration.seconds_per_exact_view("sideways")


def test_the_extra_views_look_ups_and_the_fidelity_studies_are_timed_once_as_the_chapters_run_them(monkeypatch, town):
    """The two calibrations of the chapters' work beside describing and rendering: a view's cache look-up on the
    town (the real call) and the fidelity chapter's fixed studies (run once, then read back from the cache)."""
    from nvslib import calibration, fidelity

    check = calibration.seconds_per_view_check(town)
    assert 0 < check < 0.05
    seconds = fidelity.fixed_studies_seconds([descriptors.get("sad")], [5])
    assert seconds > 0
    monkeypatch.setattr(fidelity, "motorcycle", lambda: pytest.fail("measured twice"))
    assert fidelity.fixed_studies_seconds([descriptors.get("sad")], [5]) == seconds
    assert calibration.seconds_per_view_check(town) == check


def test_the_identity_controls_views_are_described_once_per_source_as_the_feature_cache_finds_them(monkeypatch, corridor):
    """Every identity view of one source is the same file content, so its feature is described once (the cache is
    keyed by content): the plan counts the distinct sources of the draws, checked on the views the grid makes."""
    from nvslib import experiment, grid_work, synthesis
    from nvslib.cache import file_hash

    small = corridor.subset(range(20), range(20))
    p = {"ks": [10, 15], "levels": ["medium"], "seeds": [0, 1, 2]}
    identity, warp = synthesis.get("identity"), synthesis.get("warp")
    lines = grid_work.grid_work([small], [descriptors.get("sad")], identity, **p)
    made = {file_hash(path) for seed in p["seeds"]
            for path in experiment.inject(small, "query", 15, "medium", seed, identity, progress=False).query_paths[-15:]}
    described = next(w for w in lines if w.label == "sad").count - 40  # the base: 20 + 20
    assert described == len(made) == len(set().union(*(experiment.injection_plan(20, 15, synthesis.Viewpoint(0, 0, 0), s)[0].tolist() for s in p["seeds"])))
    assert described < 45  # three draws of 15 from 20 sources overlap
    views = next(w for w in grid_work.grid_work([small], [descriptors.get("sad")], warp, **p) if w.label == "sad")
    assert views.count - 40 == 45  # a warped view depends on its viewpoint: each is its own


def test_the_figure_lines_count_the_panels_the_figures_draw(corridor):
    """The plan's panels of the PR-curve and novel-view chapters are the axes their figures draw (the calibration
    times one such panel, cached)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nvslib import calibration, experiment, figures, synthesis

    small = corridor.subset(range(12), range(12))
    used = [descriptors.get("sad").bind(small), descriptors.get("hog").bind(small)]
    injected = experiment.inject(small, "query", 4, "large", 0, synthesis.get("identity"), progress=False)
    fig = figures.curve_rows(small, injected, used, label="+4")
    assert len(fig.axes) == figures.curve_rows.panels({}, 1, len(used))
    fig = figures.novel_view_panel(small, synthesis.get("warp"), levels=["small", "large"])
    images = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(images) == figures.novel_view_panel.panels({"levels": ["small", "large"]}, 1, 0)
    plt.close("all")
    seconds = calibration.seconds_per_figure_panel()
    assert 0 < seconds < 2 and calibration.seconds_per_figure_panel() == seconds


def test_a_chapters_start_is_measured_on_stub_chapters_run_side_by_side_as_the_build_runs_chapters(monkeypatch):
    """The plan's start of a chapter is timed, not assumed: ``side_by_side`` stub chapters through the build's own
    runner (papermill, a kernel each, at once), their mean; cached, so the next plan does not run them again."""
    from nvslib import calibration
    from nvslib.book import runner

    with calibration.chapter_threads(1):
        seconds = runner.seconds_of_chapter_start(2)
        assert 0.3 < seconds < 60  # a kernel's start and the imports take real time

        def not_again(*args):
            raise AssertionError("the stub chapters ran again")

        monkeypatch.setattr(runner, "_run_one", not_again)
        assert runner.seconds_of_chapter_start(2) == seconds  # from the calibration cache
