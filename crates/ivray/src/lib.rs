//! The embeddable facade: load an Inventor scene, lower it to a render scene, render, save.
pub use inventor;
