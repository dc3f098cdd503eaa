title: "Novel View Synthesis for Visual Place Recognition — a reproducible evaluation"
author: nvslib
copyright: "2026"
only_build_toc_files: true
execute:
  execute_notebooks: "off"   # chapters are executed by papermill (make book), never by Sphinx
exclude_patterns: ["book/_static/*", ".pytest_cache/*", ".venv/*", "_build/*", "data/*", "notebooks/*", "tests/*", "benchmarks/*", "src/*", "README.md"]
html:
  use_repository_button: false
  home_page_in_navbar: true
sphinx:
  config:
    html_show_copyright: false
    html_static_path: ["book/_static"]
    html_css_files: ["nvslib.css"]
    suppress_warnings: ["mystnb.unknown_mime_type"]
