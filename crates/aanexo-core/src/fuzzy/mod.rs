//! Fuzzy inference compatible with MATLAB's Fuzzy Logic Toolbox: the membership functions, Mamdani
//! and Sugeno inference with MATLAB's numbers, and the `.fis` file format.

pub mod fis_file;
pub mod membership;
pub mod system;
#[cfg(test)]
mod tests;

pub use membership::{MembershipFunction, MfKind};
pub use system::{
    FisSpec, FisType, FuzzySystem, Rule, Variable, Workspace, INPUT_OUT_OF_RANGE, INVALID_INPUT,
    NO_RULE_FIRED,
};

impl FuzzySystem {
    /// Read a system from `.fis` text; errors name the line.
    pub fn from_fis_str(text: &str) -> Result<FuzzySystem, String> {
        FuzzySystem::new(fis_file::parse(text)?)
    }

    /// The system as `.fis` text (reads back to the identical system).
    pub fn to_fis_string(&self) -> String {
        fis_file::write(self.spec())
    }
}

/// The paper's fuzzy system (SPEC §6), as shipped in the Python package's data folder.
pub const PAPER_FIS: &str = include_str!("../../../../python/aanexo/data/paper_aan.fis");
