# The SUMO-equipped CI job: runs .ci/run, the one source of what CI checks, on Ubuntu (whose
# apt sumo, 1.18 on 24.04, takes the place of Debian 12's 1.15 as the older TraCI API).
# .ci/run installs what it needs itself (python3-venv, Debian's sumo, the pinned SUMO 1.28 from
# PyPI into .venv, the reference packages and the test LLM under target/), so this file only
# provides Rust, root for apt and a cache.
name: ci

on:
  push:
  pull_request:
  workflow_dispatch:

jobs:
  ci:
    runs-on: ubuntu-24.04
    timeout-minutes: 120
    steps:
      - uses: actions/checkout@v4

      - uses: dtolnay/rust-toolchain@stable
        with:
          components: rustfmt, clippy

      # Cargo's registry and build outputs, plus what the test harness downloads once:
      # the pinned SUMO (.venv), the reference venv (highway-env, SB3, torch) and the test LLM.
      - uses: actions/cache@v4
        with:
          path: |
            ~/.cargo/registry/index
            ~/.cargo/registry/cache
            ~/.cargo/git/db
            target
            .venv
          key: ${{ runner.os }}-ci-${{ hashFiles('Cargo.lock', 'tests/common/reference.rs', 'tests/common/llm.rs') }}
          restore-keys: |
            ${{ runner.os }}-ci-

      # .ci/run calls apt-get and the Slurm test starts a single-node cluster: both need root.
      - name: .ci/run
        run: sudo --preserve-env=PATH,HOME,CARGO_HOME,RUSTUP_HOME -E bash .ci/run
