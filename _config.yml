title: "Novel View Synthesis for Visual Place Recognition — a reproducible evaluation"
author: nvslib
copyright: "2026"
only_build_toc_files: true
execute:
  execute_notebooks: "off"   # chapters are executed by papermill (make book), never by Sphinx
exclude_patterns: ["book/_static/*", "book/_ext/*", ".pytest_cache/*", ".venv/*", "_build/*", "data/*", "notebooks/*", "tests/*", "benchmarks/*", "src/*", "README.md"]
html:
  use_repository_button: false
  home_page_in_navbar: true
sphinx:
  local_extensions:
    nvslib_html: book/_ext
  extra_extensions: ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
  config:
    autodoc_member_order: "bysource"
    autodoc_typehints: "description"
    napoleon_google_docstring: false
    napoleon_numpy_docstring: true
    myst_heading_anchors: 3
    html_show_copyright: false
    html_context: {default_mode: "light"}   # the theme logs a console error on a first visit without it
    html_static_path: ["book/_static"]
    html_css_files: ["nvslib.css"]
    suppress_warnings: ["mystnb.unknown_mime_type"]
