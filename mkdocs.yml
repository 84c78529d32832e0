site_name: metazoo
site_description: A plugin-based meta-reinforcement-learning framework with a zoo of baselines.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  figures/
nav:
  - Home: index.md
  - Writing plugins: writing-plugins.md
  - Hooks: hooks.md
  - Task families: families.md
  - Tuning: tuning.md
  - Benchmarks: benchmarks.md
  - Results: results.md
  - Methods:
      - EMERALD: methods/emerald.md
      - CaDM: methods/cadm.md
      - VariBAD: methods/varibad.md
      - PEARL: methods/pearl.md
      - RMF-RL: methods/rmf.md
      - RNN-HN: methods/rnn-hn.md
      - VI-HN: methods/vi-hn.md
      - PPO-EP: methods/ep.md
      - Stacked: methods/stacked.md
      - No meta-learning: methods/none.md
      - Oracle (task given): methods/oracle.md
  - API reference:
      - Overview: api/index.md
      - Interfaces: api/interfaces.md
      - History: api/history.md
      - Configuration: api/config.md
      - Plugins and registry: api/plugins.md
      - Testing kit: api/testing.md
      - Errors: api/errors.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
