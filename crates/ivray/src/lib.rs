//! The embeddable facade: load an Inventor scene, lower it to a render scene, render, save.
pub use inventor;
mod lower;
pub mod output;
pub use lower::{lower, read_env, EnvFile, LowerError, LowerOptions, LowerStats, Lowered};
