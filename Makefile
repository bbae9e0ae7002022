# The two commands of the README:
#   make demo   the bundled drive through the whole stack (sets everything up first)
#   make test   lint, format check, type check and the whole test suite
.PHONY: demo test setup setup-test lint clean

VENV := .venv/bin

setup:
	@scripts/bootstrap.sh

setup-test:
	@scripts/bootstrap.sh --test

demo: setup
	$(VENV)/vehicle-stack demo --out out/demo

lint: setup-test
	$(VENV)/ruff check vehicle_stack tests
	$(VENV)/ruff format --check vehicle_stack tests
	$(VENV)/mypy vehicle_stack
	$(VENV)/lint-imports

test: lint
	$(VENV)/python -m pytest -q -n 2 --dist loadscope --durations=25

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
