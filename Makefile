# The two set-up commands of the README. Both install what they need on a fresh machine:
# the MuJoCo shared library (scripts/fetch-mujoco.sh) and the Rust dependencies (cargo).
.PHONY: main test mujoco

mujoco:
	./scripts/fetch-mujoco.sh

# The main job.
main: mujoco
	cargo run --release -- bench env --env hopper
	cargo run --release -- bench env --env humanoid --steps 5000

# The whole test suite, built with optimisation.
test: mujoco
	cargo test --release
