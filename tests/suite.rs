//! One test binary for every integration test that needs nothing but Rust, `python3` and what
//! the tests provision themselves: one link instead of one per file, and one pool of test
//! threads, so that a file's long test no longer leaves the other cores idle while the next
//! file waits. The files that `.ci/run` also runs on their own (against Debian's SUMO, with
//! libsumo, Slurm or the Python package) stay binaries of their own: `env`, `traci_sumo`,
//! `libsumo`, `processes`, `slurm`, `python_pkg`. Run one file's tests with
//! `cargo test --release --test suite -- FILE::`.

mod common;

mod cli;
mod codec;
mod corpus;
mod crosscheck_python;
mod dqn;
mod eval_nets;
mod highway_env;
mod kill;
mod llm;
mod llm_exact;
mod llm_faults;
mod nets;
mod pictures;
mod report;
mod rliable;
mod run_dir;
mod sb3;
mod scenarios;
mod sumo_driver;
mod sweep;
mod traci_faults;
mod traffic;
mod train_envs;
mod train_sumo;
mod vector;
