//! Muscle effort from surface EMG: the streaming band-pass, the sliding RMS, the adaptive maximum
//! and the signal-quality checks (SPEC §5). The band-pass is designed in Python with scipy and
//! run here as a cascade of second-order sections; [`filter`] also runs a cascade offline at
//! zero phase, and designs the chattering index's 2nd-order low-pass.

pub mod effort;
pub mod filter;
pub mod rms;

pub use effort::{EffortConfig, EffortEstimator, EffortSample, MuscleEffort, QualityMonitor};
pub use filter::{butterworth_lowpass2, SosFilter};
pub use rms::SlidingRms;
