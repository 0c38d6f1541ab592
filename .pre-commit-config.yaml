# pre-commit install   (then every commit runs these; `pre-commit run --all-files` runs them now)
# The hooks run the ruff and mypy of the active environment (pip install ".[lint]"), configured
# in pyproject.toml, so a commit is checked exactly as .ci/run checks it.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (the public API, as configured in pyproject.toml)
        entry: mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi]
