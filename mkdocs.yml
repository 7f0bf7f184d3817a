# The docs site: `mkdocs build --strict` (or `mkdocs serve`), from the repository's root, with the docs
# extra installed (`pip install -e .[docs]`; scripts/setup.sh does). tests/test_docs.py builds it.
site_name: xpgrl
site_description: Mechanical search toolkit - XPG-RL and its baselines on one shared PyBullet environment
docs_dir: docs
strict: true

theme:
  name: material
  font: false  # no web fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# The CLI reference (cli.md) is generated from the typer app at every build.
hooks:
  - docs/hooks/cli_reference.py

exclude_docs: |
  hooks/

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - The environment: environment.md
      - Perception: perception.md
      - Sensing and execution models: sensing.md
      - Agents: agents.md
      - XPG-RL's training signal: xpgrl.md
      - Baselines: baselines.md
      - Extending: extending.md
      - Records and reports: records-and-reports.md
      - Running on a Ray cluster: ray.md
      - Speed: speed.md
  - CLI reference: cli.md
  - Results:
      - How these pages are made: results/index.md
      - "Threshold grid under realistic sensing (e9bc812)": results/threshold-grid/index.md
      - "Floor, realistic sensing: tables (16df624)": results/floor/realistic/tables.md
      - "Floor, ideal sensing: tables (16df624)": results/floor/ideal/tables.md
      - "Smoke run: 2 scenes per count (7ba8344)": results/reproduce-2-scenes/index.md
