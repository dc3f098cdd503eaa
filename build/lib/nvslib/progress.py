"""The progress bar every long loop uses: tqdm's notebook bar where ipywidgets is
installed, its text bar elsewhere, without tqdm's "IProgress not found" warning
in a notebook that lacks ipywidgets (the text bar is then the right choice)."""

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="IProgress not found")
    from tqdm.auto import tqdm

__all__ = ["tqdm"]
