"""The book: chapters that call the library, and the driver that builds them.

* :mod:`nvslib.book.chapter`: what a chapter's notebook calls (its opening, the inputs that can be had, the
  provenance box). Re-exported here: a notebook does ``from nvslib import book; book.open_chapter(...)``.
* :mod:`nvslib.book.profiles`: what each profile runs.
* :mod:`nvslib.book.build`: the build (fetch, plan, run the chapters with papermill, Jupyter Book);
  ``python -m nvslib.book`` runs it. A chapter never imports it.
"""

from .chapter import (
                      Chapter,
                      load_datasets,
                      load_depth_sources,
                      load_descriptors,
                      open_chapter,
                      scene_of,
                      setup_chapter,
                      what_made_this,
)
from .profiles import PROFILES

__all__ = ["Chapter", "PROFILES", "load_datasets", "load_depth_sources", "load_descriptors", "open_chapter", "scene_of",
           "setup_chapter", "what_made_this"]
