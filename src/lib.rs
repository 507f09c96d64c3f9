//! sumo-llm-rl: the SUMO traffic simulator coupled with reinforcement learning and small
//! local LLMs, reproducing "Are LLMs The Way Forward? A Case Study on LLM-Guided
//! Reinforcement Learning for Decentralized Autonomous Driving" on SUMO networks.
//!
//! Layers, each depending only on those below it:
//! `cli` -> `sweep` / `bench` / `eval` -> `agent` -> `env` -> `sim` -> `traci` (wire codec, connection,
//! launcher), with `scenario`, `provision` (finding and installing SUMO), `fsutil` and
//! `named` (enums by name) below.

pub mod agent;
pub mod bench;
pub mod cli;
pub mod env;
pub mod eval;
pub mod fsutil;
pub mod llm;
pub mod named;
pub mod provision;
pub mod replay;
pub mod report;
pub mod run;
pub mod scenario;
pub mod show;
pub mod sim;
pub mod sweep;
pub mod traci;
