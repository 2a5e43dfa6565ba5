# The documentation site: `bash tools/build_docs.sh` (strict: every warning fails).
# Needs the `docs` extra: python3 -m pip install -e ".[docs]".
site_name: musclecontrib
site_description: >-
  Individual muscle contributions to ground reaction and to joint contact, ligament
  and bone forces during gait (Moissenet, Chèze & Dumas 2017).
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    primary: indigo

# Links the pages make must resolve inside the site; links to files outside docs/
# (src/, benchmarks/, ../shared/) are turned into plain text by the hook below,
# which still fails the build when such a file does not exist in the repository.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn

hooks:
  - tools/mkdocs_hooks.py

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - def_list
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.inlinehilite

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - tools/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            docstring_section_style: table

nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Using the command line: usage.md
  - CLI reference: reference/cli.md
  - API reference:
      - Overview: reference/index.md
      - Reading trials (io): reference/io.md
      - Signals and preprocessing: reference/signals.md
      - Model: reference/model.md
      - Kinematics: reference/kinematics.md
      - Dynamics: reference/dynamics.md
      - Static optimisation: reference/optimisation.md
      - Contributions: reference/contributions.md
      - Analysis and results: reference/analysis.md
      - Report: reference/report.md
      - Pipeline and settings: reference/pipeline.md
  - Topics:
      - Reading C3D files: c3d_reading.md
      - Marker protocols: protocols.md
      - OpenSim's files (TRC, MOT, ExternalLoads): opensim_files.md
      - Gait events when the file has none: gait_events.md
      - Subject-specific knee contact points: knee_contact_points.md
      - Patellofemoral mechanism on TLEM 2.0: patellofemoral_tlem2.md
      - The muscle cost: muscle_cost.md
      - The heel-strike artefact: impact_artefact.md
      - EMG-informed static optimisation: emg_informed.md
      - The batched QP solver: qp_solver.md
      - Individual contributions: contributions.md
      - The contribution metric: contribution_metric.md
  - Validation:
      - The default settings: default_choice.md
      - Reference data: validation.md
      - In vivo (Knee Grand Challenge): in_vivo.md
      - Gaps with the paper: paper_gaps.md
      - Performance: performance.md
      - Memory on long trials: memory.md
      - Results of 2026-12-18: results_2026-12-18.md
