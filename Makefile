# Two commands: `make studio` (the main job) and `make test` (the whole suite). Both bootstrap.
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup studio test bench clean

setup:
	@bash scripts/bootstrap.sh

studio: setup
	$(BIN)/ogvla-studio studio --session sessions/sample-pickup --policy demo --port $(or $(PORT),8080) --push-port $(or $(PUSH_PORT),8081)

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/ogvla-studio bench geometry
	$(BIN)/ogvla-studio bench codec
	$(BIN)/ogvla-studio bench studio
	$(BIN)/ogvla-studio bench rerun

clean:
	rm -rf out .pytest_cache
