site_name: polyseg_mol
site_description: >-
  Method-of-lines solvers for the polydisperse granular size-segregation model
  of Marks, Rognon & Einav (2012)
docs_dir: docs
exclude_docs: |
  _ext/
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_ext/sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            docstring_options:
              ignore_init_summary: true
            show_if_no_docstring: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Choosing a method: choosing-a-method.md
  - Scenes: scenes.md
  - Python API: api.md
  - CLI: cli.md
  - Integrators: integrators.md
  - Studies: studies.md
  - Calibration: calibration.md
  - Verification: verification.md
  - Performance: performance.md
  - Extending: extending.md
  - API reference: reference.md
