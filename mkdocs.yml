# The documentation site: pip install -e ".[docs]" && mkdocs serve (or mkdocs build --strict,
# as CI does: a broken link, a missing page or a docstring mkdocstrings cannot read fails it).
site_name: fwa-mj
site_description: MuJoCo validation rig for flapping-wing aircraft flight controllers
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: mkdocs
  navigation_depth: 3
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Guides:
      - Scenario files: guides/scenarios.md
      - Your own controller: guides/controller.md
      - Components: guides/components.md
      - The two plants, flying by the wings: guides/flapping.md
      - The ornithopter autopilot: autopilot.md
      - Actuator-level commands: actuator_commands.md
      - The aerodynamic database: aero_database.md
      - Sensors, estimators and wind: guides/sensors.md
      - Comparisons and sweeps: guides/sweeps.md
      - Recordings and reports: guides/recordings.md
      - Time histories as data: guides/data.md
      - When a run fails: guides/failures.md
      - Security: guides/security.md
      - Reinforcement learning: rl.md
  - Reference:
      - Scenario keys: reference/scenario.md
      - Metrics keys: reference/metrics.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Background:
      - What the rig found: findings.md
      - Flapping results: flapping_results.md
      - How the rig reads the article: article.md
      - Design decisions: design.md
      - Performance: performance.md
      - Scaling to a cluster: scaling.md
      - Testing: testing.md
      - Time step study: timestep_study.md
      - Paper reproduction: paper_reproduction.md
