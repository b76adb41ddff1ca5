site_name: mnekf-cosim
site_description: Online identification of two-mass electric drives by Modelica/FMI co-simulation with NEKF and MNEKF estimators
docs_dir: docs
exclude_docs: |
  hooks.py
  __pycache__/
  findings/
theme:
  name: material
  features: [navigation.sections, content.code.copy]
extra_css:
  - stylesheets/extra.css
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Identifying your drive: identifying.md
  - Scenario files and third-party plants: scenarios.md
  - Results: results.md
  - Exporting: exporting.md
  - Studies: studies.md
  - The paper's results and findings: paper.md
  - The model: model.md
  - The estimators: estimators.md
  - Architecture: architecture.md
  - Rebuilding the FMUs: rebuilding.md
  - Benchmarks: benchmarks.md
  - Reference:
      - Scenario keys: reference/scenario-keys.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
