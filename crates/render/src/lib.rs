//! The render core: shapes, two-level BVH, cameras, lights, samplers, shading and film.
//! No Inventor names and no I/O: the `ivray` crate lowers scenes into [`SceneDesc`].

mod accel;
mod bvh;
mod bvh4;
#[cfg(target_arch = "x86_64")]
mod bvh_packet;
mod camera;
mod film;
mod integrator;
mod overlay;
mod ray;
mod raytrace;
mod sampler;
mod scene;
mod shade;
mod shapes;
mod simd;
#[cfg(test)]
mod testing;
pub mod texture;
mod triangle;

pub use accel::{Scene, SceneError, SceneStats, SkipReason, SkippedInstance};
pub use bvh::Aabb;
pub use camera::{bounding_sphere, CameraError, RayGenerator, Viewport};
pub use film::{
    quantize, srgb_encode, Aovs, ColorMode, Frame, RenderError, RenderSettings, RenderStats,
    MAX_PIXELS,
};
pub use integrator::{render, render_region, RegionFrame, RenderControl, Window, MAX_LAYERS};
pub use overlay::{gl_width, MAX_WIDTH};
pub use ray::{Hit, Interaction, Ray};
pub use raytrace::{
    reflect, refract, trace_pixel, HitRecord, PixelTrace, RayCounts, RayKind, ShadowRecord,
    TreeRay, MAX_SHADOW_LAYERS,
};
pub use sampler::{Sampler, SamplerError, SamplerKind, MAX_SPP};
pub use shade::{
    fog_factor, orient_normal, spot_factor, LightSample, ShadeContext, Shading, SurfaceColor,
};

pub use texture::{
    RayCone, TexGen, Texture, TextureError, TextureId, TextureMap, TextureModel, Wrap,
};

pub use scene::{
    Camera, Cone, CropFrame, Cylinder, Environment, FogKind, Instance, Label, Light, LightKind,
    LightSetId, Lighting, LineSegment, Material, MaterialId, Mesh, MeshId, Overlay, OverlayPoint,
    OverlayVertex, Projection, SceneDesc, Shape, Sidedness, ViewportMapping,
};
