# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview) or
# `mkdocs build --strict` (what tests/test_docs_site.py runs; any warning fails it).
site_name: marlmpc
site_description: Multi-agent actor-critic model predictive control (MA-AC-MPC) in JAX
docs_dir: docs
use_directory_urls: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Guide:
      - Library: guide/library.md
      - "MPC layer tutorial": guide/mpc_layer.md
      - "Adding a task": guide/new_task.md
      - "Worked example": guide/worked_example.md
      - Deploying: deploying.md
  - Shipped policies:
      - policies/index.md
      - landing_mpc_robust: policies/landing_mpc_robust.md
      - landing_mpc_safe: policies/landing_mpc_safe.md
      - landing_mlp_robust: policies/landing_mlp_robust.md
      - landing_mpc: policies/landing_mpc.md
      - landing_mlp_256x2: policies/landing_mlp_256x2.md
      - pe_mpc_256x2: policies/pe_mpc_256x2.md
      - pe_mpc_safe_256x2: policies/pe_mpc_safe_256x2.md
      - pe_mlp_512x2: policies/pe_mlp_512x2.md
  - Reproduction:
      - "Pursuit-evasion": results/pursuit_evasion.md
      - Landing: results/landing.md
      - "Learning at the published settings": results/fidelity_learning.md
      - "Training cost": results/training_cost.md
      - "Constraint-aware MPC actors": results/constraints.md
      - "JaxMARL simple spread": results/jaxmarl_simple_spread.md
      - Fidelity: fidelity.md
  - API reference:
      - reference/index.md
      - marlmpc.api: reference/api.md
      - marlmpc.mpc: reference/mpc.md
      - marlmpc.policies: reference/policies.md
      - marlmpc.envs: reference/envs.md
      - marlmpc.mappo: reference/mappo.md
      - marlmpc.deploy: reference/deploy.md

# Generated tables that the results pages quote from; served with the site, not in the nav.
not_in_nav: |
  /results/fidelity/pursuit_baselines.md
  /results/fidelity/pursuit_baselines_no_randomization.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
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
            docstring_style: google
            # Several docstrings document two arguments on one line ("a, b: ..."), which
            # griffe would report as unknown parameters.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_submodules: true
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            # Signatures go in a code box of their own, wrapped by ruff (the docs extra) at
            # line_length, one parameter a line: a longer line would be cut off at the
            # box's edge (60 fits a method's box, nested three deep, at the theme's
            # narrowest two-sidebar width). Without ruff or black installed they stay one
            # long line, and the build says so.
            separate_signature: true
            line_length: 60
            show_signature_annotations: true
            signature_crossrefs: true
            heading_level: 2
            filters: ["!^_"]
