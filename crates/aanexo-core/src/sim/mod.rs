//! Simulation: the uncertain, disturbed plant, the integrator and the closed loop.

pub mod closed_loop;
pub mod integrate;
pub mod noise;
pub mod person;
pub mod plant;

pub use closed_loop::{ClosedLoop, Log};
pub use person::{Muscle, Person, PersonConfig, PersonKind};
pub use plant::{Disturbance, HumanTorque, Plant};
