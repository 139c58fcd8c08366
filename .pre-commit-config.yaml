# pre-commit install   (then these run on every commit; `pre-commit run --all-files` runs them now)
# Local hooks: they use the ruff and mypy that `pip install -e ".[test]"` pins, so a commit
# is checked exactly as .ci/run checks it, and no hook repository is fetched.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
