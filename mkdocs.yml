site_name: mcquad
site_description: Continuous-time Monte-Carlo policy evaluation under an observation budget
repo_name: mcquad
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
  make_figures.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/cli_reference.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.arithmatex:
      generic: true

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
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Evaluate your policy (SB3, torch, ONNX): evaluate.md
      - An expensive reward model: tutorials/expensive-reward.md
      - Reproduce Figures 1 and 2: tutorials/reproduce.md
      - A sweep on Dask or Ray: tutorials/cluster.md
  - Concepts: concepts.md
  - Methods: methods.md
  - Intervals: intervals.md
  - Results:
      - The paper and beyond: results.md
      - Figure 2's report: figure2-report.md
  - Guarantees: guarantees.md
  - Extending mcquad: extending.md
  - Reference:
      - Python API: api.md
      - Command line: cli.md
      - Design and contracts: DESIGN.md
      - Facts from the paper: paper-facts.md
  - Changelog: changelog.md
