//! Control: desired trajectories, the sliding-mode law, and the assist-as-needed controller that
//! ties them to the sEMG effort and the fuzzy system (Figure 2).

pub mod aan;
pub mod observer;
pub mod smc;
pub mod trajectory;

pub use aan::{AanController, AanUnit, Combine, Lead, TickOutput};
pub use observer::MomentumObserver;
pub use smc::{SlidingMode, SmcParams};
pub use trajectory::Trajectory;
