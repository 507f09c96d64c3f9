//! sumo-llm-rl: the SUMO traffic simulator coupled with reinforcement learning and small
//! local LLMs, reproducing "Are LLMs The Way Forward? A Case Study on LLM-Guided
//! Reinforcement Learning for Decentralized Autonomous Driving" on SUMO networks.
//!
//! # Architecture
//!
//! Each layer depends only on those below it:
//!
//! ```text
//! cli                     flags -> option structs, one call per command
//!  -> run / sweep / bench one run's directory; grids of runs; speed tables
//!   -> eval / agent       episodes -> metrics; policies, the DQN and its training loop
//!    -> llm / env         prompts -> HTTP -> cached answers; actions -> observations, rewards
//!     -> sim              the Simulator trait: one policy step of SUMO, frames of the ego
//!      -> traci           bytes <-> values (pure codec), TCP connection, SUMO launcher
//! ```
//!
//! What flows down is a [`scenario::Scenario`] (a validated `.sumocfg` with its ego), an
//! [`env::EnvConfig`] and [`agent::dqn::DqnConfig`] read from `configs/`, and actions; what
//! flows up is [`env::StepOutcome`]s (observation, reward, termination and the per-step record),
//! then episodes, metrics and result files. [`provision`] finds or installs SUMO, [`fsutil`]
//! writes every result atomically, [`named`] gives the library's enums their names, and
//! [`report`], [`replay`] and [`show`] read run directories back.

pub mod agent;
pub mod bench;
pub mod cli;
pub mod env;
pub mod eval;
pub mod fonts;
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
pub mod traffic;
