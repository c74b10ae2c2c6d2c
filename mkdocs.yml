site_name: usvgnc
site_description: Path-following guidance, control and simulation for unmanned surface vehicles (Bibuli et al., JFR 2009)
docs_dir: docs
site_dir: build/site
strict: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorial: tutorial.md
  - Metrics: metrics.md
  - Equations to code: equations.md
  - Comparing guidance laws: compare.md
  - Driving a boat (run, sitl, NMEA, logs): runtime.md
  - Web GUI: gui.md
  - Models and methods:
      - Guidance laws: guidance-laws.md
      - Charlie model: charlie-model.md
      - Charlie calibration: calibration.md
      - Lag and leeway (fidelity): fidelity.md
      - Fidelity fit, as calibrated: fidelity-fit.md
      - Otter model: otter-model.md
      - Navigation: navigation.md
  - API reference: api.md

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - toc.follow

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 3
