# The project's own checks before a commit (`pre-commit install`); the settings live in pyproject.toml.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: ruff check
        language: system
        types: [python]
