format: jb-book
root: book/intro
parts:
  - caption: The paper, reproduced
    chapters:
      - file: book/results/01_baseline
      - file: book/results/02_inclusion
      - file: book/results/03_query_vs_reference
      - file: book/results/04_grid
      - file: book/results/05_novel_views
      - file: book/results/06_pr_curves
  - caption: Reference
    chapters:
      - file: book/results/07_descriptors
      - file: book/reproduce
