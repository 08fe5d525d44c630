//! aanexo-core: the engine of aanexo, an assist-as-needed controller for rehabilitation
//! exoskeletons (Delgado, Gonzalez & Yihun, *Machines* 2023, 11, 671).
//!
//! Pure Rust, no Python. The dynamics follow Pinocchio's split between a constant [`Model`] and a
//! reusable [`Data`] workspace: build a `Data` once per model, then every algorithm call reuses its
//! buffers and allocates nothing.

pub mod dynamics;
pub mod model;
pub mod spatial;
mod model_toml;
mod urdf;

pub use dynamics::Data;
pub use model::{Limits, Model, ModelError};

/// The paper's model (Tables 1–2, read as SPEC §1), as shipped in the Python package's data folder.
pub const PAPER_MODEL_TOML: &str = include_str!("../../../python/aanexo/data/paper.toml");
