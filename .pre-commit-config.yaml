# pre-commit install   (hook repositories cannot be fetched on these machines: local hooks
# run the project's own pinned ruff and mypy from .venv, the same as `make lint`)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (pyproject.toml [tool.mypy])
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
