# The docs site: `pip install -e '.[docs]' && mkdocs build --strict` (CI does it), then open site/index.html,
# or `groupmood serve` shows it at /docs-site/. No network at build or view time: no Google fonts, no CDN.
site_name: groupmood
site_description: How groups of people felt in front of a social robot, and when.
site_url: ""
docs_dir: docs
site_dir: site
use_directory_urls: false  # site/ opens from the file system too (page.html, not page/)
strict: true
theme:
  name: material
  font: false  # Material's default loads Google Fonts; the system fonts need no network
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    primary: blue grey
    accent: blue
plugins:
  - search
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - def_list
  - attr_list
  - abbr
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      auto_append:
        - docs/includes/abbreviations.md
not_in_nav: |
  /includes/*
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - The dashboard: guides/dashboard.md
      - The command line: guides/cli.md
      - Live streams and robots: guides/live.md
      - ROS bags: guides/rosbags.md
      - Privacy: guides/privacy.md
      - Access and limits: guides/access.md
      - Login and the API token: guides/tokens.md
      - Several machines: guides/deployment.md
      - Training and site adaptation: guides/training.md
      - Teach it a site: guides/adapt.md
  - Reference:
      - REST and websocket API: reference/api.md
      - JSON and CSV formats: reference/formats.md
      - Settings and environment: reference/settings.md
      - Command line: reference/cli.md
  - How it works: how-it-works.md
  - Benchmarks:
      - Overview: benchmarks/index.md
      - Each choice on its own: benchmarks/ablation.md
      - Speed: benchmarks/speed.md
      - Reading groups: benchmarks/group-emotion.md
      - Reading faces: benchmarks/reader.md
      - Telling people apart: benchmarks/identity.md
      - Changes of expression and person: benchmarks/changes.md
      - Teaching it a site: benchmarks/adapt.md
      - Service and dashboard: benchmarks/dashboard.md
      - Hardening: benchmarks/hardening.md
  - Model card: model-card.md
  - Glossary: glossary.md
  - Changelog: changelog.md
