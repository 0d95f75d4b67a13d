//! The embeddable facade: load an Inventor scene, lower it to a render scene, render, save.
pub use inventor;
mod lower;
pub mod output;
mod pipeline;
pub use lower::{
    lower, read_env, EnvFile, InstanceSource, LowerError, LowerOptions, LowerStats, Lowered,
    ShortPolygons,
};
pub use pipeline::{
    prepare, prepare_file, CameraOverride, Error, PrepareOptions, Prepared, Timings,
};
pub use render;
