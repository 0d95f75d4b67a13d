//! What shading a block's camera hits eight at a time needs of an instance and of its
//! lights (`frame::raytrace::lanes`): the cases whose light terms are plain arithmetic,
//! looked up once, so that the lanes compute exactly what [`ShadeContext::light_terms_of`]
//! and [`ShadeContext::local_base_of`] compute one hit at a time.

use glam::Vec3;

use super::{only_local, FrameLight, ShadeContext};
use crate::scene::{LightKind, Lighting, Sidedness};

/// The most lights (the headlight included) a set may have for its hits to be shaded in
/// lanes; hits under larger sets are shaded one at a time.
pub(crate) const LANE_LIGHTS: usize = 4;

/// A light whose term at a hit is arithmetic only: a point light (L and the distance from
/// the hit, attenuated), or one whose L is fixed for the frame (directional lights).
/// Spot lights are not lane lights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum LaneLightKind {
    Point { position: Vec3 },
    Fixed { l: Vec3 },
}

/// A lane light, with the number [`ShadeContext::light_terms_of`] gives it (0 for the
/// headlight, k + 1 for the k-th light of the set).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneLight {
    pub index: u32,
    pub kind: LaneLightKind,
    pub color: Vec3,
}

/// The lights of one light set as lanes see them, in the order of the Phong sum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneLights {
    len: usize,
    lights: [LaneLight; LANE_LIGHTS],
}

impl LaneLights {
    /// The headlight (when there is one) and the set's lights, or `None` when one of them
    /// is no lane light or there are more than [`LANE_LIGHTS`].
    pub(super) fn of(headlight: Option<&FrameLight>, set: &[FrameLight]) -> Option<LaneLights> {
        let none = LaneLight {
            index: 0,
            kind: LaneLightKind::Fixed { l: Vec3::ZERO },
            color: Vec3::ZERO,
        };
        let mut out = LaneLights {
            len: 0,
            lights: [none; LANE_LIGHTS],
        };
        let numbered = headlight
            .map(|l| (0, l))
            .into_iter()
            .chain(set.iter().enumerate().map(|(k, l)| (k + 1, l)));
        for (index, light) in numbered {
            let kind = match (light.fixed, light.light.kind) {
                (Some((l, _)), _) => LaneLightKind::Fixed { l },
                (None, LightKind::Point { position }) => LaneLightKind::Point { position },
                _ => return None,
            };
            let slot = out.lights.get_mut(out.len)?;
            *slot = LaneLight {
                index: u32::try_from(index).ok()?,
                kind,
                color: light.light.color,
            };
            out.len += 1;
        }
        Some(out)
    }

    /// The lights, in order.
    pub(crate) fn as_slice(&self) -> &[LaneLight] {
        self.lights.get(..self.len).unwrap_or_default()
    }
}

/// What the lanes read of a hit's instance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LaneSurface {
    /// The interaction's colour: the material's diffuse colour and transparency.
    pub color: [f32; 4],
    /// [`ShadeContext::local_base_of`]: emissive + ambient.
    pub base: Vec3,
    /// Two-sided lighting: the normal is flipped where the ray sees the back (§4.9).
    pub two_sided: bool,
    /// The instance's light set.
    pub light_set: u32,
    /// Opaque and no mirror: the hit's colour is its local colour alone
    /// (`Tracer::opaque_colour`'s test of the same material).
    pub opaque: bool,
}

impl ShadeContext<'_> {
    /// The lane view of instance `instance`, or `None` when its hits need what the lanes do
    /// not do: an unlit (BASE_COLOR) or specular material, a texture, per-part colours, a
    /// material the description lacks, or a light set with other than lane lights.
    #[inline(always)]
    pub(crate) fn lane_surface(&self, instance: u32) -> Option<LaneSurface> {
        let inst = self.desc.instances.get(instance as usize)?;
        let m = self.desc.materials.get(inst.material.0 as usize)?;
        let plain = m.lighting == Lighting::Phong
            && m.specular == Vec3::ZERO
            && m.texture.is_none()
            && m.part_colors.is_empty();
        if !plain || self.lane_lights(inst.lights.0).is_none() {
            return None;
        }
        Some(LaneSurface {
            color: [m.diffuse.x, m.diffuse.y, m.diffuse.z, m.transparency],
            base: self.lit_base(m),
            two_sided: inst.sidedness == Sidedness::TwoSided,
            light_set: inst.lights.0,
            opaque: only_local(m.transparency, m.reflective),
        })
    }

    /// The lane lights of light set `set` (the headlight first), `None` when the set has
    /// other lights or is not in the description.
    #[inline(always)]
    pub(crate) fn lane_lights(&self, set: u32) -> Option<&LaneLights> {
        self.lane_light_sets.get(set as usize)?.as_ref()
    }

    /// The point lights' attenuation coefficients (quadratic, linear, constant).
    pub(crate) fn attenuation(&self) -> Vec3 {
        self.desc.environment.attenuation
    }
}
