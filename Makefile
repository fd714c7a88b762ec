# The two set-up commands of the README. Both install what they need on a fresh machine:
# the MuJoCo shared library (scripts/fetch-mujoco.sh) and the Rust dependencies (cargo).
.PHONY: main test mujoco

mujoco:
	./scripts/fetch-mujoco.sh

# The main job: a short BGAIL training on Hopper from the shipped demonstrations, then its
# evaluation over 50 trajectories.
main: mujoco
	cargo run --release -- train --env hopper --algo bgail --iters 300 --out checkpoints/runs/main
	cargo run --release -- eval --checkpoint checkpoints/runs/main/last.safetensors --episodes 50

# A Python with numpy, safetensors, Gymnasium's MuJoCo tasks, Minari and schemathesis, for the tests
# of the numpy recipe (docs/http.md), of the Python clients (clients/python) against zoo serve, and
# the schema-driven fuzzing of zoo serve. The stamp names the package set, so a venv made for an
# older set is completed.
INTEROP := .venv-interop/.zoo-packages-6
$(INTEROP):
	python3 -m venv .venv-interop
	.venv-interop/bin/pip install --quiet numpy safetensors "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 "minari[create,hdf5]==0.5.4" schemathesis==4.32.5 tensorboard==2.20.0 pillow==13.0.0
	touch $@

# The whole test suite, built with optimisation.
test: mujoco $(INTEROP)
	ZOO_PYTHON=$(CURDIR)/.venv-interop/bin/python cargo test --release
