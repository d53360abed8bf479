site_name: tire-env
site_description: Gymnasium environments for ABS and traction control on an intelligent tire
repo_name: tire-env
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false          # no web fonts fetched by the built site
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      primary: blue grey

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]

validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Physics: physics.md
  - Intelligent tire: intelligent-tire.md
  - Controllers and RL: controllers-and-rl.md
  - Traction: traction.md
  - Reliability: reliability.md
  - Testing: testing.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Distributed (Ray): distributed.md
  - Architecture: architecture.md
  - Changelog: changelog.md
  - API reference:
      - Environments: api/envs.md
      - Physics: api/physics.md
      - Sensors and estimators: api/sensing.md
      - Agents: api/agents.md
