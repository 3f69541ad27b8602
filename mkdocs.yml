site_name: sosmc-gym
site_description: >-
  A Gymnasium benchmark of an RT-robot with DC-motor dynamics, the adaptive second-order sliding mode
  controller of the paper, Kelly's controller and RL agents.
docs_dir: docs
strict: true
exclude_docs: |
  /_griffe/

theme:
  name: material
  # no Google Fonts: the system fonts, so that the site works offline (tests/test_docs_offline.py)
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.arithmatex:
      generic: true

# MathJax 3.2.2 (Apache-2.0, docs/javascripts/mathjax/LICENSE) vendored from the npm package: its tex-svg.js is
# self-contained (fonts as SVG paths), so the formulas render offline; the configuration comes first
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-svg.js

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_griffe/rst_to_markdown.py:RstToMarkdown
            docstring_style: numpy
            docstring_options:
              ignore_init_summary: true
            show_if_no_docstring: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            # signatures in the headings, without annotations (the parameter tables give the types); a
            # separate signature would be formatted by one ruff subprocess per object, a third of the build
            separate_signature: false
            show_signature_annotations: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 2

nav:
  - Home: index.md
  - Installation: install.md
  - Environments: environments.md
  - Contexts: contexts.md
  - Atlas and export: atlas.md
  - Reference controllers: controllers.md
  - Tuned baselines: tuning.md
  - The metric: metric.md
  - The leaderboard: leaderboard.md
  - Reproducing the paper: reproduction.md
  - Batched env and speed: vector-env.md
  - RL agents and training: rl.md
  - The ILC yardstick: ilc.md
  - Ray and sweeps: ray.md
  - Rendering and plots: rendering.md
  - From benchmark to experiment: experiments.md
  - Command line: cli.md
  - Reliability: reliability.md
  - Development: development.md
  - Specification: spec.md
  - Symbols: symbols.md
  - API reference:
      - sosmc_gym: api/sosmc_gym.md
      - base utilities: api/base.md
      - sosmc_gym.sim: api/sim.md
      - sosmc_gym.controllers: api/controllers.md
      - sosmc_gym.envs: api/envs.md
      - sosmc_gym.policies: api/policies.md
      - sosmc_gym.bench: api/bench.md
      - sosmc_gym.bench.leaderboard: api/bench_leaderboard.md
      - sosmc_gym.bench.reproduce: api/bench_reproduce.md
      - sosmc_gym.bench.sweep: api/bench_sweep.md
