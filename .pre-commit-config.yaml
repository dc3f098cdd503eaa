# pre-commit install: ruff on every commit, from make setup's environment (the same version and settings the
# test suite's tests/test_lint.py runs).
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
