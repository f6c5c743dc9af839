# The checks CI runs (.ci/run), as local hooks: they use the tools of the active environment
# (pip install -e ".[lint]"), so they need no download and run the pinned versions.
#   pre-commit install          # once: run them on every commit
#   pre-commit run --all-files  # what CI runs
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: codespell
        name: codespell
        entry: codespell
        language: system
        types_or: [python, markdown, toml, yaml, rst, text]
      - id: ty
        name: ty check (mas_quant_env)
        entry: ty check
        language: system
        pass_filenames: false
        files: ^mas_quant_env/
