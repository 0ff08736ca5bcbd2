site_name: ado-gym
site_description: A Gymnasium benchmark for model selection in MPPI (Adaptive Dynamics Orchestration)
repo_name: ado-gym
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Architecture: architecture.md
  - The world: world.md
  - The models: models.md
  - The planner: planner.md
  - ADO: ado.md
  - The environment: env.md
  - Commands: commands.md
  - Selectors: selectors.md
  - Models and selectors of your own: plugins.md
  - Your own selector on the benchmark: own-selector.md
  - "The joint action: model and budget": joint.md
  - Evaluation: evaluation.md
  - Offline RL: offline.md
  - Running on a cluster: cluster.md
  - Benchmarks: benchmarks.md
  - Results: results.md
  - The selector leaderboard: leaderboard.md
  - Reliability: reliability.md
  - API reference: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            docstring_options:
              # docstrings name related parameters together ("E, V, C: (n,) ...")
              warn_unknown_params: false
              warn_missing_types: false
