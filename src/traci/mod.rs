//! Our TraCI client: the pure wire codec ([`codec`], [`protocol`]), one TCP connection
//! ([`connection`]), the typed command API ([`client`]) and the `sumo` launcher
//! ([`launcher`]), which checks through [`peer`] that it is connected to its own child.
//!
//! Reference: SUMO's TraCI protocol pages and `tools/traci/*.py`.

pub mod client;
pub mod codec;
pub mod connection;
pub mod constants;
pub mod error;
pub mod launcher;
pub mod peer;
pub mod protocol;

pub use client::{Client, Collision, VehicleSpec, Version};
pub use codec::Value;
pub use error::TraciError;
pub use launcher::{launch, LaunchError, LaunchOptions, SumoProcess};
pub use protocol::{Filter, SubscriptionResponse, VarResult};
