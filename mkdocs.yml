site_name: gantry-rc
site_description: >-
  Repetitive control of a three-axis gantry robot: NMSS disturbance-observer repetitive
  control with anti-windup, simulated in MuJoCo.
docs_dir: docs
repo_url: ""
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_css:
  - stylesheets/extra.css
extra_javascript:
  - javascripts/mathjax-config.js
  - assets/mathjax/tex-chtml.js
exclude_docs: |
  hooks.py
nav:
  - Home: index.md
  - Tutorials:
      - Your first run and recording: tutorials/first-run.md
      - Swapping and switching controllers: tutorials/controllers.md
      - Reproducing the paper's case studies: tutorials/case-studies.md
      - Identifying the axes and designing from the fit: tutorials/identify.md
      - Bringing your own controller: tutorials/plugin.md
      - A robustness sweep: tutorials/sweep.md
      - The steppable environment from Python: tutorials/environment.md
      - Exporting a controller to C for a real drive: tutorials/export.md
  - Guides:
      - Runs: guides/runs.md
      - Designing, identifying, reproducing: guides/commands.md
      - Loop analysis: guides/analysis.md
      - Robustness sweeps: guides/sweeps.md
      - From Python: guides/python.md
      - Your own controller: guides/plugins.md
  - Explanation:
      - The NMSS disturbance-observer design: explanation/nmss.md
      - Realizations, and where the project departs from the paper: explanation/departures.md
      - The rig and its sources: explanation/rig.md
      - The rig's effects and the belt: explanation/effects.md
      - The figures' convergence in the physics step: explanation/convergence.md
      - Baselines, with and without feedforward: explanation/baselines.md
      - Studies: explanation/studies.md
      - The paper's claims, measured: explanation/results.md
      - Reproducibility: explanation/reproducibility.md
      - Performance: explanation/performance.md
  - Reference:
      - Configuration files: reference/configuration.md
      - Commands: reference/cli.md
      - Run directories and summaries: reference/outputs.md
      - Identified models: reference/models.md
      - Python API: reference/api.md
      - Layout of the code: reference/layout.md
