site_name: flexlink
site_description: Symbolic code generation, simulation and control of planar flexible-link manipulators
docs_dir: docs
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Describe your own arm: own-arm.md
  - Fit your arm: identify.md
  - Plan a motion: optimize.md
  - Scenario reference: scenario.md
  - Coordinates: coordinates.md
  - The derivation: derivation.md
  - Outputs: outputs.md
  - Viewer: view.md
  - Parameter vector: parameters.md
  - Command line: cli.md
  - Exported controller: export.md
  - Python API: api.md
  - Recursive forward dynamics: recursive.md
  - Gymnasium environments: gym.md
  - Limits: limits.md
  - Sweeps: sweep.md
  - Layout: layout.md
  - Results: results.md
# formulas in $...$ / $$...$$ (docs/derivation.md): pymdown-extensions comes with mkdocstrings (the docs
# extra); MathJax typesets them in the browser (without it the page shows the TeX source)
markdown_extensions:
  - pymdownx.arithmatex:
      generic: true
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            docstring_style: sphinx
            show_signature_annotations: true
            separate_signature: true
