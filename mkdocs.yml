site_name: mvsblocks
site_description: Composable PyTorch building blocks for learning-based multi-view stereo (DDR-Net, ICCV 2021)
repo_name: mvsblocks
docs_dir: docs
exclude_docs: |
  _hooks/
site_dir: site
# the site opens from disk (site/index.html under file://): links name .html files, not folders
use_directory_urls: false
# docs/_hooks/offline.py: equations to MathML at build time; the built site checked for what breaks offline
hooks:
  - docs/_hooks/offline.py

theme:
  name: material
  font: false  # the system fonts: the site works offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

plugins:
  - search
  # search from file://: the index also as search/search_index.js (the worker stand-in is extra.polyfills)
  - offline
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_hooks/griffe_rst.py:RstTouches
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra:
  # loaded in every page's head; a local one named iframe-worker keeps the offline plugin from adding a CDN copy
  polyfills:
    - javascripts/iframe-worker.js

nav:
  - Getting started: index.md
  - Multi-view stereo in 10 minutes: primer.md
  - Conventions: conventions.md
  - Architecture: architecture.md
  - Blocks:
      - Overview: blocks.md
      - Homography warp: blocks/homography.md
      - Cost volume: blocks/cost_volume.md
      - Soft-argmin: blocks/soft_argmin.md
      - REM: blocks/rem.md
      - Next-stage ranges: blocks/ranges.md
      - Clamp-refined loss: blocks/clamp_loss.md
      - DDRNet: blocks/ddrnet.md
  - Guides:
      - REM in your own network: guides/rem_in_your_net.md
      - The loss in CasMVSNet-style training: guides/loss_dropin.md
      - Porting CasMVSNet to mvsblocks: guides/porting-casmvsnet.md
      - Official checkpoints: guides/official_checkpoints.md
      - "Your photos → point cloud": guides/photos.md
      - Reconstructing your data: reconstruction.md
      - Training: training.md
  - Results:
      - Shipped weights: weights.md
      - Training history of the weights: training-history.md
      - The range study: study.md
      - Benchmarks: benchmarks.md
  - FAQ and troubleshooting: faq.md
  - What the library fixes: fixes.md
  - API reference:
      - Top level: api/index.md
      - "Blocks: geometry": api/geometry.md
      - "Blocks: cost": api/cost.md
      - "Blocks: regression": api/regression.md
      - "Blocks: ranges": api/ranges.md
      - "Blocks: losses": api/losses.md
      - "Blocks: nn": api/nn.md
      - "Blocks: models": api/models.md
      - "Blocks: validation": api/validation.md
      - io (file formats): api/io.md
      - data: api/data.md
      - synthetic (renderer): api/synthetic.md
      - fusion: api/fusion.md
      - metrics: api/metrics.md
      - baselines: api/baselines.md
      - "Apps: estimators, weights, CLI": api/apps.md
      - "Apps: training": api/training.md
      - "Apps: reconstruct": api/reconstruct.md
      - "Apps: evaluation, panel and study": api/evaluation.md
      - "Apps: report": api/report.md
  - Changelog: changelog.md
