# The docs site: `pip install -e ".[docs]" && mkdocs build --strict` (tests/test_docs.py builds it in CI)
site_name: softarm-gym
site_description: Gymnasium environments, MuJoCo model and classical baseline for a planar soft arm (Marchese et al., ICRA 2014)
site_url: https://softarm-gym.readthedocs.io
repo_url: https://github.com/softarm-gym/softarm-gym
edit_uri: ""
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  /_hooks/
  /headline/
  /boards/
  /history/
  /reproduction/*.json
  /reproduction/*.csv
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_hooks/rst.py:RstToMarkdown
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
validation:
  links:
    not_found: warn
    absolute_links: info
    unrecognized_links: info
nav:
  - Home: index.md
  - Guide:
      - The environments: envs.md
      - The model: model.md
      - The controller: control.md
      - Rig-grade realism: realism.md
      - Training: training.md
      - Comparison: comparison.md
      - Leaderboard: leaderboard.md
      - Leaderboard, path tracking: leaderboard_path.md
      - System identification: sysid.md
      - The real rig: hardware.md
      - Paper reproduction: reproduction/README.md
  - Project:
      - Architecture: architecture.md
      - Performance: performance.md
      - Security: security.md
  - Probes:
      - "Shipped policy at 3M steps: leaderboard": probes/residual_memory_ppo_20s_3m/leaderboard.md
      - "Shipped policy at 3M steps: headline": probes/residual_memory_ppo_20s_3m/headline/headline.md
      - "LSTM residual on the tuning arms": probes/residual_lstm_ppo_tuning/headline.md
  - API reference:
      - Environments: api/envs.md
      - Tasks: api/tasks.md
      - Backends and parameters: api/backend.md
      - Controllers: api/control.md
      - Policies and learners: api/learning.md
      - Evaluation: api/evaluation.md
      - Hardware: api/hardware.md
      - System identification: api/sysid.md
      - Leaderboard: api/leaderboard.md
