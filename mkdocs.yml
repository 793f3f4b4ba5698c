site_name: ilc_pin
site_description: Iterative learning control for any URDF robot arm, on Pinocchio
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - scripts/mkdocs_hooks.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - User guide:
      - Getting started: guide/getting-started.md
      - Notation and the laws: guide/notation.md
      - Configuration reference: guide/configuration.md
      - Robots and your own arm: guide/robots.md
      - Norm-optimal ILC and the check: guide/learning.md
      - Constrained ILC: guide/learning-laws.md
      - Results on disk: guide/results.md
      - Figures and the viewer: guide/viewer.md
      - The replay page: guide/viewing.md
      - Real robots: guide/real-robots.md
      - A Franka arm through libfranka: guide/franka.md
      - Measured trial formats: measured-data.md
      - Measured logs and session folders: guide/measured-logs.md
      - "Measurement timing: when J is the arm's J": guide/measurement-timing.md
      - MuJoCo: guide/mujoco.md
      - Sweeps: guide/sweeping.md
      - Sweep files, limits and exit codes: guide/sweeps.md
      - The paper's examples: guide/paper.md
      - How ilc_pin reads the paper: paper-reading.md
      - Performance: guide/performance.md
      - Input checks: guide/input-checks.md
      - Development: guide/development.md
      - Testing: guide/testing.md
  - Architecture: architecture.md
  - API reference:
      - Public API: api/index.md
      - Records, loop, root: api/core.md
      - config: api/config.md
      - model: api/model.md
      - sim: api/sim.md
      - io: api/io.md
      - learning: api/learning.md
      - store: api/store.md
      - session: api/session.md
      - sweep: api/sweep.md
