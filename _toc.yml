format: jb-book
root: book/intro
parts:
  - caption: Using nvslib
    chapters:
      - file: book/guide/getting_started
      - file: book/guide/data
      - file: book/guide/descriptors
      - file: book/guide/synthesizers
      - file: book/guide/command_line
      - file: book/guide/library
      - file: book/guide/rerun
      - file: book/guide/cluster
      - file: book/guide/performance
      - file: book/guide/troubleshooting
  - caption: The paper, reproduced
    chapters:
      - file: book/results/01_baseline
      - file: book/results/02_inclusion
      - file: book/results/03_query_vs_reference
      - file: book/results/04_grid
      - file: book/results/12_reference_grid
      - file: book/results/05_novel_views
      - file: book/results/06_pr_curves
      - file: book/results/15_reproduction
  - caption: Beyond the paper
    chapters:
      - file: book/results/08_uncertainty
      - file: book/results/09_controls
      - file: book/results/10_wide_viewpoints
      - file: book/results/11_fidelity
      - file: book/results/13_why_auc_moves
      - file: book/results/14_extra_views
      - file: book/results/16_ground_to_air
  - caption: Reference
    chapters:
      - file: book/results/07_descriptors
      - file: book/api/index
        sections:
          - file: book/api/datasets
          - file: book/api/descriptors
          - file: book/api/synthesis
          - file: book/api/experiment
          - file: book/api/metrics
          - file: book/api/augment
          - file: book/api/aerial
          - file: book/api/studies
          - file: book/api/work
          - file: book/api/tables
          - file: book/api/figures
          - file: book/api/diagnostics
          - file: book/api/stats
          - file: book/api/cluster
          - file: book/api/plugins
          - file: book/api/registry
          - file: book/api/street
