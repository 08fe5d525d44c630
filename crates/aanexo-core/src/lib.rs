//! aanexo-core: the engine of aanexo, an assist-as-needed controller for rehabilitation
//! exoskeletons (Delgado, Gonzalez & Yihun, *Machines* 2023, 11, 671).
//!
//! Pure Rust, no Python. The dynamics follow Pinocchio's split between a constant [`Model`] and a
//! reusable [`Data`] workspace: build a `Data` once per model, then every algorithm call reuses its
//! buffers and allocates nothing.

// Index loops over joints read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod dynamics;
pub mod emg;
pub mod fuzzy;
pub mod hw;
pub mod model;
mod model_toml;
pub mod sim;
pub mod spatial;
mod urdf;

pub use dynamics::Data;
pub use model::{Limits, Model, ModelError};

/// The paper's model (Tables 1–2, read as SPEC §1), as shipped in the Python package's data folder.
pub const PAPER_MODEL_TOML: &str = include_str!("../../../python/aanexo/data/paper.toml");
