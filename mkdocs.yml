# The manual: `mkdocs serve` to read it, `mkdocs build --strict` (scripts/test does) to check it.
site_name: tlog
site_description: Data logging and linkage depth control for tractors doing draught cultivation
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - search.highlight
    - content.code.copy
plugins:
  - search
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - attr_list
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
# the command-line pages are linked from reference/cli/index.md, one a top-level command
not_in_nav: |
  /reference/cli/*.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
# Every page must be in the nav (validation.omitted_files: warn, so strict fails): the commented
# entries are other issues' pages, in their places.
nav:
  - Home: index.md
  - Technician:
      - technician/index.md
      - Quick start: technician/quick-start.md
      - Installing on the appliance: technician/installing.md
      - Configuring a tractor: technician/configuring.md
      - The rolling radius: technician/rolling-radius.md
      - Real tractor inputs: technician/inputs.md
      - A stock ISOBUS tractor: technician/isobus.md
      - Recording: technician/recording.md
      - The display: technician/display.md
      - Faults and what to do: technician/faults.md
      - Recovering a file: technician/recovering.md
      - The fleet link: technician/fleet-link.md
  - Agronomist:
      - agronomist/index.md
      - The web app: agronomist/web-app.md
      - Fields and seasons: agronomist/fields-and-seasons.md
      - Passes and quick maps: agronomist/passes.md
      - Exports into farm software: agronomist/exports.md
      - What each layer means: agronomist/layers.md
      - Slip and soil resistance: agronomist/slip-and-soil-resistance.md
  - Engineer:
      - engineer/index.md
      - Layout: engineer/layout.md
      - The models: engineer/models.md
      - The live loop: engineer/live-loop.md
      - The controller: engineer/controller.md
      - The supervisor: engineer/supervisor.md
      - The simulator and its validation: engineer/simulator.md
      - The comparison: engineer/comparison.md
      - Inside a recording: engineer/recording-file.md
      - Replay, verify and view: engineer/replay-verify.md
      - Messages: engineer/messages.md
      - ISOBUS and J1939: engineer/isobus.md
      - The codec: engineer/codec.md
      - The web app's internals: engineer/web-app.md
      - Libraries: engineer/libraries.md
      - Benchmarks: engineer/benchmarks.md
      - Performance: engineer/performance.md
  - Operations:
      - operations/index.md
      - Setting up a fleet: operations/fleet-setup.md
      - The fleet's nodes: operations/fleet.md
      - The office: operations/office.md
      - The summary database: operations/database.md
      - Serving the web app: operations/serve.md
      - Backups: operations/backups.md
      - Installing and upgrading: operations/upgrades.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli/index.md
      - Changes: changelog.md
