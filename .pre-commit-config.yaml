# ruff, as CI runs it (line length and rules in pyproject.toml). The hooks are local and use the
# ruff of the active environment (pip install -e ".[test]" brings it): pre-commit cannot clone
# hook repositories from every machine camgeo is built on.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
