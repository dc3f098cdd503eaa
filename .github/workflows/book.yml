# Build the book (the paper profile, as a plain `make book` does) and publish it on GitHub Pages.
# Enable it once: the repository's Settings -> Pages -> Source: "GitHub Actions".
name: book

on:
  push:
    branches: [main]
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

concurrency:
  group: pages
  cancel-in-progress: false

jobs:
  build:
    runs-on: ubuntu-latest
    timeout-minutes: 120
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Cache the datasets, weights and the cache of features and views
        uses: actions/cache@v4
        with:
          path: |
            data
            ~/.cache/torch
          key: nvslib-data-${{ hashFiles('constraints.txt') }}
          restore-keys: nvslib-data-
      - name: Build the book
        run: make book BOOK_ARGS="--profile paper"
        env:
          MPLBACKEND: Agg
      - uses: actions/upload-pages-artifact@v3
        with:
          path: _build/html

  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
