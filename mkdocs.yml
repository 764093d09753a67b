site_name: physarum-jax
site_description: A JAX simulator of slime-mould path planning by morphological adaptation
repo_url: https://github.com/physarum-jax/physarum-jax
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - Command line: cli.md
      - The model: model.md
      - Grow mode: grow.md
      - The flow model: flow.md
      - Outputs: outputs.md
      - The planner: planner.md
      - "Design notes": design-notes.md
      - Tuning: tuning.md
  - Results:
      - Reproducing the paper: reproduction.md
      - Fidelity: fidelity.md
      - Accuracy of the optimum: accuracy.md
      - Performance: performance.md
      - Result files: results/README.md
  - Tutorials:
      - Path quality across a sweep: tutorials/path_quality.ipynb
      - Reproducibility by seed: tutorials/seed_reproducibility.ipynb
      - A study's analysis: tutorials/study_analysis.ipynb
      - Tuning curves: tutorials/tuning_curves.ipynb
      - "The flow model and its gradients": tutorials/flow_model.ipynb
  - API reference: api.md
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocs-jupyter:
      execute: false        # the notebooks' stored outputs, as tests/test_notebooks.py keeps them
      include: ["tutorials/*.ipynb"]
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
