//! The render core: shapes, two-level BVH, cameras, lights, samplers, shading and film.
//! No Inventor names and no I/O: the `ivray` crate lowers scenes into [`SceneDesc`].

mod accel;
mod bvh;
#[doc(hidden)]
pub mod fixtures;
mod frame;
mod geometry;
mod memory;
mod ray;
mod scene;
mod shading;
mod simd;
#[cfg(test)]
mod testing;

pub use shading::texture;

pub use accel::{Scene, SceneError, SceneStats, SkipReason, SkippedInstance};
pub use bvh::Aabb;
pub use frame::camera::{bounding_sphere, CameraError, RayGenerator, Viewport};
pub use frame::film::{
    quantize, srgb_encode, Aovs, ColorMode, Frame, RenderError, RenderSettings, RenderStats,
    MAX_PIXELS,
};
pub use frame::integrator::{
    render, render_region, RegionFrame, RenderControl, Window, MAX_LAYERS,
};
pub use frame::overlay::{gl_width, MAX_WIDTH};
pub use frame::raytrace::{
    reflect, refract, trace_pixel, HitRecord, PixelTrace, RayCounts, RayKind, ShadowRecord,
    TreeRay, MAX_SHADOW_LAYERS,
};
pub use frame::sampler::{Sampler, SamplerError, SamplerKind, MAX_SPP};
pub use ray::{Hit, Interaction, Ray};
pub use shading::{
    fog_factor, orient_normal, spot_factor, LightSample, ShadeContext, Shading, SurfaceColor,
};

pub use shading::texture::{
    RayCone, TexGen, Texture, TextureError, TextureId, TextureMap, TextureModel, Wrap,
};

pub use scene::{
    Camera, Cone, CropFrame, Cylinder, Environment, FogKind, Instance, Label, Light, LightKind,
    LightSetId, Lighting, LineSegment, Material, MaterialId, Mesh, MeshId, Overlay, OverlayPoint,
    OverlayVertex, Projection, SceneDesc, Shape, Sidedness, ViewportMapping,
};
