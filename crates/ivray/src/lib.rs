//! The embeddable facade: load an Inventor scene, lower it to a render scene, render, save.
pub use inventor;
mod lower;
pub mod output;
mod pipeline;
pub use lower::{
    decode_sgi, load_texture_files, lower, read_env, read_image, Decoded, EnvFile, InstanceSource,
    LowerError, LowerOptions, LowerStats, Lowered, ShortPolygons, TextureFile, TextureFileLimits,
};
pub use pipeline::{
    prepare, prepare_file, CameraOverride, Error, PrepareOptions, Prepared, Timings,
};
pub use render;
