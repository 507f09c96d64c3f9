//! Shared test helpers: the SUMO under test and the shipped scenarios.
//!
//! The SUMO under test is chosen explicitly, never taken from `PATH`: the pinned 1.28 in the
//! project's `.venv` (provisioned by the same code the binary uses), or the installation named
//! by `SUMO_UNDER_TEST` (a SUMO home, a bin directory or a `sumo` binary; `.ci/run` sets it to
//! Debian's 1.15 for a second pass of the TraCI tests).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use sumo_llm_rl::provision::{self, Origin, SumoInstall};
use sumo_llm_rl::scenario::Scenario;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn sumo() -> &'static SumoInstall {
    static SUMO: OnceLock<SumoInstall> = OnceLock::new();
    SUMO.get_or_init(
        || match std::env::var_os("SUMO_UNDER_TEST").filter(|s| !s.is_empty()) {
            Some(p) => SumoInstall::from_path(Path::new(&p), Origin::Explicit)
                .unwrap_or_else(|e| panic!("SUMO_UNDER_TEST={}: {e}", Path::new(&p).display())),
            None => provision::pinned(&root()).unwrap_or_else(|e| panic!("pinned SUMO: {e}")),
        },
    )
}

/// The pinned 1.28 (the cross-check with Python needs its venv).
pub fn pinned() -> &'static SumoInstall {
    static SUMO: OnceLock<SumoInstall> = OnceLock::new();
    SUMO.get_or_init(|| provision::pinned(&root()).unwrap_or_else(|e| panic!("pinned SUMO: {e}")))
}

pub fn scenario(name: &str) -> Scenario {
    Scenario::load(name, &root()).unwrap_or_else(|e| panic!("{name}: {e}"))
}
