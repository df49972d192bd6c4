# Local hooks running what `make test` runs, fastest first, with the tools of the project's
# virtualenv (`make setup` creates .venv): nothing is downloaded at commit time.
#   pre-commit install                         # codespell, ruff and mypy before each commit
#   pre-commit install --hook-type pre-push    # and the unit tests before each push
# Every hook checks the whole tree (pass_filenames: false), as `make lint typecheck unit` do.
# The unit tests take minutes, so they run before a push, not before each commit.
repos:
  - repo: local
    hooks:
      - id: codespell
        name: codespell
        entry: .venv/bin/codespell
        language: system
        pass_filenames: false
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check .
        language: system
        types: [python]
        pass_filenames: false
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check .
        language: system
        types: [python]
        pass_filenames: false
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: pytest
        name: pytest (unit)
        entry: .venv/bin/python -m pytest -n 2 --dist loadfile -q
        language: system
        types: [python]
        pass_filenames: false
        stages: [pre-push]
