site_name: omnihinf
site_description: Nonlinear H-infinity control and H-infinity Kalman filtering of four-wheel omnidirectional robots
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

nav:
  - Home: index.md
  - Architecture: ARCHITECTURE.md
  - Errata: errata.md
  - Results:
      - Measured results: results.md
      - Reproducing Section 6: reproduce.md
      - Comparison: compare.md
      - Designing for the sample period: sampled.md
      - Reliability and faults: faults.md
      - Rate and latency: latency.md
      - Speed: speed.md
  - Using it:
      - Built-in references: paths.md
      - Runs and outputs: runs.md
      - Planning: planning.md
      - Report and animation: report.md
      - Studies on Dask: studies.md
      - Ecosystem: ecosystem.md
      - MuJoCo plant: mujoco.md
      - Identifying your robot: identify.md
      - ROS 2: ros2.md
      - The C core: core.md
  - API reference:
      - api/index.md
      - The robot model: api/model.md
      - The H-infinity controller: api/control.md
      - Estimation: api/estimation.md
      - Simulation: api/sim.md
      - Planning: api/planning.md
      - Gymnasium: api/gym.md
      - python-control: api/interop.md
      - The C core: api/core.md
      - Code generation: api/codegen.md
      - ROS 2: api/ros.md
      - Protocols: api/protocols.md
      - Errors: api/errors.md
      - Experiments: api/experiments.md
      - Figures, pages and animations: api/presentation.md
      - Where studies run: api/runtime.md

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - tools/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
