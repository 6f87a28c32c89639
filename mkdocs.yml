# The documentation site: `mkdocs build --strict` (tests/system/test_docs_site.py builds it in
# `make test`; the built site/ is not committed). Pages are docs/*.md; the API reference
# (docs/api/*.md) is generated from the docstrings by mkdocstrings and written by
# `python scripts/record_docs_figures.py --api`.
site_name: oft_control
site_description: Adaptive output-feedback tracking control of robot arms with bounded torques
docs_dir: docs
strict: true
theme:
  name: mkdocs
exclude_docs: |
  recorded/
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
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
            show_root_full_path: false
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
nav:
  - Home: README.md
  - Using oft:
      - Running oft: running.md
      - The paper's experiment: paper.md
      - Your own arm: your_arm.md
      - Your own trajectory: trajectories.md
      - Plants and friction: plants.md
      - Identification: identification.md
      - Tuning: tuning.md
      - The arm survey: survey.md
      - Sensors: sensors.md
      - The online controller: online.md
      - Experiments: experiments.md
      - Animation: animation.md
      - Results: results.md
      - Speed: speed.md
      - Your data: data.md
  - Theory: theory.md
  - Contributing: contributing.md
  - API reference:
      - oft_control: api/oft_control.md
      - model: api/model.md
      - regressor: api/regressor.md
      - controllers: api/controllers.md
      - simulation: api/simulation.md
      - results: api/results.md
      - experiments: api/experiments.md
      - tuning: api/tuning.md
      - viz: api/viz.md
      - viz.animation: api/viz.animation.md
