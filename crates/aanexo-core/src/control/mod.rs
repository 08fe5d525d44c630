//! Control: desired trajectories (and, with the closed loop, the sliding-mode law).

pub mod trajectory;

pub use trajectory::Trajectory;
