# Local hooks: `pip install pre-commit && pre-commit install`. CI does not run these;
# .ci/run runs the same checks (ruff check, ruff format --check, mypy).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
  - repo: https://github.com/pre-commit/mirrors-mypy
    rev: v2.4.1
    hooks:
      - id: mypy
        files: ^src/
        additional_dependencies: ["numpy>=1.24", "click>=8.1", "rich>=13"]
