# The documentation site: `make docs` builds it into build/docs with --strict (a broken link or reference
# fails, in `make test` too: tests/test_docs.py); `make docs-ref` regenerates docs/reference/ from the code.
site_name: mbd-multirotor
site_description: Model-based design toolchain for robust multirotor flight control
docs_dir: docs
site_dir: build/docs
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]
  palette:
    - scheme: default
markdown_extensions:
  - admonition
  - attr_list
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
            show_source: false
            show_root_heading: true
            members_order: source
            docstring_style: sphinx
# the results, speed and generated-figure sections are rendered from results/*.json, build/*/report.json
# and generated/ at build time (never typed; a missing run is said so on the page)
hooks:
  - mbd/app/docs/hooks.py
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Your own controller and vehicle: projects.md
  - "Worked example: INDI": your-own-controller.md
  - Airframes and motor loss: airframes.md
  - The paper's laws: laws.md
  - Metrics: metrics.md
  - Guides:
      - SIL: guides/sil.md
      - Generated C: guides/codegen.md
      - FMUs and co-simulation: guides/fmu.md
      - Cross build and PIL: guides/pil.md
      - HIL over MAVLink: guides/hil.md
      - Robustness campaigns: guides/campaigns.md
      - ULog: guides/ulog.md
      - 3D view (Rerun): guides/rerun.md
      - Python API: guides/api.md
      - Example notebook: guides/notebook.md
  - Bad input and the cache: bad-input.md
  - Testing: testing.md
  - Results and speed: results.md
  - Reference:
      - Parameters: reference/parameters.md
      - Command line: reference/cli.md
      - Scenario files: reference/scenario-format.md
      - Campaign files: reference/campaign-format.md
      - Description schema: reference/description-schema.md
      - Test modules: reference/tests.md
  - Changelog: changelog.md
