site_name: drillid
site_description: Torsional stick-slip of drill strings - calibration, diagnosis, stochastic stability, robust design
repo_url: ""
docs_dir: docs
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Theory: theory.md
  - Calibration: calibration.md
  - Calibration of the lab record: calibration-lab.md
  - Identification on records drillid did not make: identification.md
  - Effect library: effects.md
  - Model discrepancy: diagnosis.md
  - Diagnosis of the lab record: diagnosis-lab.md
  - Open-world discovery: discovery.md
  - Stochastic model and sweep: stochastic.md
  - Posterior: posterior.md
  - Robust minimum speed: design.md
  - Top-drive models: top_drive.md
  - Top-drive control: control.md
  - CLI reference: cli.md
  - Validation: validation.md
  - Performance: performance.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - mkdocs-click
