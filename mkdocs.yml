site_name: mjformation
site_description: Formation controllers for differential-drive robots, on the exact unicycle and in MuJoCo physics
docs_dir: docs
site_dir: site
strict: true

# generate.py writes the generated blocks (python docs/generate.py) and is not a page; results/
# holds the measurements it renders.
exclude_docs: |
  *.py
  results/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Scenario files: scenarios.md
      - Command line: cli.md
      - Run directories and arrays: runs.md
      - Metrics: metrics.md
      - Videos and plots: videos-and-plots.md
      - Communication: communication.md
      - Obstacles and the safety filter: safety.md
      - Comparing, sweeps and Table 1: compare-and-sweeps.md
      - Python API: api.md
      - Your own controller: controllers.md
      - RL environment: env.md
      - Robotarium scripts: robotarium.md
  - The model: model.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - Dependencies: dependencies.md
  - Writing these docs: contributing-docs.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 3
            docstring_style: sphinx
            show_signature_annotations: true
            separate_signature: false

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
