//! From a built scene to a frame: camera rays (`camera`), sample placement (`sampler`), the
//! tile loop of the viewer's model with transparency and AOVs (`integrator`), the recursive
//! model (`raytrace`), lines, points and labels drawn over the samples (`overlay`), and what a
//! render returns (`film`).

pub(crate) mod camera;
pub(crate) mod film;
pub(crate) mod integrator;
pub(crate) mod overlay;
pub(crate) mod raytrace;
pub(crate) mod sampler;
