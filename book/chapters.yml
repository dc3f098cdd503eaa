# One entry per chapter: source notebook, executed output, and its full (paper-scale) parameters. A parameter has
# one spelling in every chapter: lists are plural (datasets, descriptors_used, targets, ks, levels, seeds), also
# where a chapter takes one value (ks: [10]); the one case a chapter studies is singular (dataset, descriptor, target).
# part: paper (the paper's tables and figures) or beyond; the profiles (nvslib.book.PROFILES) read it.
# study: what the chapter computes, a study of nvslib.work.studies() (or a list of them): the plan asks it what it will
# compute from the chapter's parameters; figures: the nvslib.figures functions the notebook draws, once per call (each
# counts its own panels). A chapter without a study is planned as its start alone.
# `make book` runs papermill over this list; the notebooks' own defaults are the small, fast ones nbval uses.
# Descriptors are selected from the registry: a list of names, {tags: [...], names: [...]} or all (every registered
# descriptor, plugins included). Tags: paper (the paper's seven), vprbench (VPR-Bench's baselines), modern (today's
# learned), stand-in (HDC-SIFT), quick, learned, weight-free. Tables order them as the paper does, then the registry.
defaults: &defaults
  datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
  descriptors_used: all   # the paper's seven, VPR-Bench's baselines, HDC-SIFT, today's learned (n/a without weights)
# The ten-seed chapters leave out CoHOG and DenseVLAD: their region matching and dense SIFT would add
# hours on two cores (see benchmarks/descriptors.py); add them to descriptors_used to include them.
seeded: &seeded
  descriptors_used: {tags: [paper, modern, stand-in], names: [hog]}
chapters:
  - name: baseline
    part: paper
    notebook: notebooks/01_baseline.ipynb
    output: book/results/01_baseline.ipynb
    study: base matrices
    parameters:
      <<: *defaults
  - name: inclusion
    part: paper
    notebook: notebooks/02_inclusion.ipynb
    output: book/results/02_inclusion.ipynb
    parameters:
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
      ks: [10, 50, 100]
  - name: query_vs_reference
    part: paper
    notebook: notebooks/03_query_vs_reference.ipynb
    output: book/results/03_query_vs_reference.ipynb
    study: injection grid
    parameters:
      <<: *defaults
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      targets: [query, reference]
      ks: [10]
      levels: [small]
      seeds: [0]
      preset: paper
  - name: grid
    part: paper
    title: "Table IV: number of views and size of viewpoint change"
    notebook: notebooks/04_grid.ipynb
    output: book/results/04_grid.ipynb
    study: injection grid
    figures: [delta_against_k]
    parameters:
      <<: *defaults
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      targets: [query]
      ks: [10, 50, 100]
      levels: [medium, large]
      seeds: [0]
      preset: paper
  - name: reference_grid
    part: paper
    title: Reference injection grid
    notebook: notebooks/04_grid.ipynb   # the grid notebook, with the views injected into the reference set
    output: book/results/12_reference_grid.ipynb
    study: injection grid
    figures: [delta_against_k]
    parameters:
      <<: *defaults
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      targets: [reference]
      ks: [10, 50, 100]
      levels: [small, medium, large]
      seeds: [0]
      preset: paper
  - name: novel_views
    part: paper
    notebook: notebooks/05_novel_views.ipynb
    output: book/results/05_novel_views.ipynb
    study: novel views
    figures: [novel_view_panel]
    parameters:
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      query_index: 40
      seeds: [0]
      levels: [small, medium, large]
  - name: pr_curves
    part: paper
    notebook: notebooks/06_pr_curves.ipynb
    output: book/results/06_pr_curves.ipynb
    study: pr curves
    figures: [curve_rows]
    parameters:
      <<: *defaults
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      ks: [100]
      levels: [large]
      seeds: [0]
  - name: reproduction
    part: paper
    notebook: notebooks/15_reproduction.ipynb
    output: book/results/15_reproduction.ipynb
    study: base matrices
    parameters:
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1]
      descriptors_used: {tags: [paper]}
  - name: descriptors
    part: paper
    notebook: notebooks/07_descriptors.ipynb
    output: book/results/07_descriptors.ipynb
    study: base matrices
    parameters:
      descriptors_used: all
      datasets: [corridor]
  - name: uncertainty
    part: beyond
    notebook: notebooks/08_uncertainty.ipynb
    output: book/results/08_uncertainty.ipynb
    study: injection grid
    figures: [interval_panels]
    parameters:
      <<: *seeded
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      ks: [10, 50, 100]
      levels: [small, medium, large]
      seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  - name: controls
    part: beyond
    notebook: notebooks/09_controls.ipynb
    output: book/results/09_controls.ipynb
    study: control grid
    figures: [control_bands]
    parameters:
      <<: *seeded
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      ks: [10, 50, 100]
      levels: [medium]
      seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  - name: wide_viewpoints
    part: beyond
    notebook: notebooks/10_wide_viewpoints.ipynb
    output: book/results/10_wide_viewpoints.ipynb
    study: viewpoint sweep
    figures: [sweep_curves]
    parameters:
      <<: *seeded
      datasets: [gardenspoint, sfu, stlucia, corridor, essex3in1, rendered]
      synthesizer_name: warp
      synthesizer_options: {}   # warp: each dataset's scene prior (depth) and camera frame
      ks: [50]
      angles: [0, 5, 10, 20, 30, 45]
      seeds: [0, 1, 2, 3, 4]
  - name: fidelity
    part: beyond
    notebook: notebooks/11_fidelity.ipynb
    output: book/results/11_fidelity.ipynb
    study: view fidelity
    figures: [ground_psnr_figure, street_view_panel, stereo_figure, edge_rule_figure]
    parameters:
      descriptors_used: {tags: [quick], names: [alexnet, netvlad, cosplace, eigenplaces]}
      positions: [0.0, 12.0, 15.0, 18.0, 24.0]   # metres from the town's first place: orbits to 20 deg stay in the open
      angles: [5, 10, 20, 30, 45]
      datasets: [gardenspoint]
  - name: why_auc_moves
    part: beyond
    notebook: notebooks/13_why_auc_moves.ipynb
    output: book/results/13_why_auc_moves.ipynb
    study: auc decomposition
    figures: [view_matches, match_examples, match_examples, similarity_image, similarity_image, fp_share_figure, rank_curves]
    parameters:
      dataset: corridor           # the one case this chapter studies: a dataset, a descriptor, a target set
      descriptor: sad
      target: query
      ks: [10, 50, 100]           # the decomposition's grid; the case: the largest k at the last level, the first seed
      levels: [medium, large]
      seeds: [0]
      synthesizer_name: warp
      synthesizer_options: {}
      n_examples: 6
  - name: extra_views
    part: beyond
    notebook: notebooks/14_extra_views.ipynb
    output: book/results/14_extra_views.ipynb
    study: extra views
    figures: [augmentation_curves, query_change_examples]
    parameters:
      descriptors_used: {tags: [quick]}
      query_offsets: [0.0, 0.5, 1.0, 2.0]
      places: 200
      seeds: [0, 1, 2]
      per_place: 4
      learned_depth: [zoedepth, depth-anything]
      datasets: [corridor, gardenspoint]
      n_jobs: 2
  - name: ground_to_air
    part: beyond
    notebook: notebooks/16_ground_to_air.ipynb
    output: book/results/16_ground_to_air.ipynb
    study: ground to air
    figures: [altitude_curves, aerial_examples]
    parameters:
      descriptors_used: {tags: [quick]}   # DenseVLAD adds about 5 minutes on two cores (its dense SIFT)
      altitudes: [1.6, 3.0, 6.0, 12.0, 25.0]   # metres above the road: the ground camera's own height, then a drone's
      places: 200
      learned_depth: [zoedepth, depth-anything]
      example_places: [40, 120]
      example_altitude: 12.0
      n_jobs: 2
