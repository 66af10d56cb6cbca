site_name: uamkit
site_description: Plan, control and simulate sequential manipulation with an over-actuated unmanned aerial manipulator.
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: blue grey
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Gallery: gallery.md
  - Concepts:
      - Architecture: concepts/architecture.md
      - The platform and its dynamics: concepts/platform.md
      - Virtual kinematic chains: concepts/vkc.md
      - The planner and its verifier: concepts/planner.md
      - Sequential and goal-level tasks: concepts/tasks.md
      - Control and the closed loop: concepts/control.md
      - The simulator's worlds: concepts/world.md
  - Tutorials:
      - Your own object: tutorials/object.md
      - Your own scenario: tutorials/scenario.md
      - Your own platform: tutorials/platform.md
      - A campaign on your own cluster: tutorials/campaign.md
      - Flying through the twin: tutorials/twin.md
  - Reference:
      - Files: reference/files.md
      - Settings: reference/settings.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Results:
      - Benchmarks: results/benchmarks.md
      - Campaigns: results/campaigns.md
  - Development: development.md
  - Changelog: changelog.md
