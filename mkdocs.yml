# The API reference, generated from the docstrings: `mkdocs build` (pip install '.[docs]') writes build/api/.
# tests/test_api_docs.py builds it (strict: a broken reference fails the test).
site_name: wbc API reference
docs_dir: docs/api
site_dir: build/api  # (build/ is git-ignored)
theme: mkdocs
nav:
  - Overview: index.md
  - Robots: robots.md
  - Tasks and constraints: tasks.md
  - Formulations: formulations.md
  - Control laws: control_laws.md
  - Solvers: solvers.md
  - Results and errors: results.md
  - Files and tools: files.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            heading_level: 2
