site_name: isph-hump
site_description: Dam-break waves over a hump by Incompressible SPH on Taichi
repo_url: ""
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide: user-guide.md
  - Tutorial: tutorial.md
  - Settings: settings.md
  - Method: method.md
  - Validation:
      - Overview: validation/index.md
      - Hydrostatic tank: validation/hydrostatic.md
      - Martin & Moyce dam break: validation/martin_moyce.md
      - Hump channel (Ozmen-Cagatay 2014): validation/ozmen2014.md
      - Sill test: validation/sill.md
      - Wall pressure (Lobovsky 2014): validation/lobovsky2014.md
  - Performance: performance.md
  - API reference: api.md
  - Changelog: changelog.md
# the dated study notes stay in the repository, out of the site
exclude_docs: |
  notes/
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: google
            show_root_heading: true
            heading_level: 3
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
