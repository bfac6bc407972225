# Two commands: `make studio` (the main job) and `make test` (the whole suite). Both bootstrap.
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup studio test bench clean

setup:
	@bash scripts/bootstrap.sh

studio: setup
	$(BIN)/ogvla-studio render --session sessions/sample-pickup --frame 0 --out out/studio
	@echo "Views and cloud written to out/studio/ (front.png top.png left.png right.png cloud.ply)"

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/ogvla-studio bench geometry
	$(BIN)/ogvla-studio bench codec

clean:
	rm -rf out .pytest_cache
