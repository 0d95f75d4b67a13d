//! SceneViewer environment files (spec §4.13): camera, environment, extra lights, headlight.
//!
//! ```text
//! #Inventor V2.0 ascii
//! Label { label "SoSceneViewer Environment v3.0" }
//! PerspectiveCamera { position -1.46 5.6 2.78 orientation -0.81 -0.57 -0.09 0.44 }
//! Environment { ambientIntensity 1 ambientColor 0.2 0.2 0.2 }
//! Group { }                       # extra lights, each a Switch holding a light
//! DirectionalLight { intensity 0.66 direction -0.28 -0.1 -0.95 }   # the headlight
//! ```

use super::camera::camera;
use super::fields::View;
use super::kinds::{resolve, Kind, Resolved};
use super::traverse::{environment, light};
use super::LowerError;
use glam::DMat4;
use inventor::{Document, NodeId, Value};
use render::{Camera, Environment, Light};

/// What a SceneViewer `.env` file sets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnvFile {
    /// Replaces the scene's camera.
    pub camera: Option<Camera>,
    /// Replaces the scene's environment (global ambient, attenuation, fog).
    pub environment: Option<Environment>,
    /// The viewer's extra lights (world space), from the light group's switched-on entries.
    pub lights: Vec<Light>,
    /// The headlight, its direction in camera space: the final DirectionalLight, or `None`
    /// (headlight off) when the file has none. Put it in [`crate::LowerOptions::headlight`].
    pub headlight: Option<Light>,
}

const LABEL: &str = "SoSceneViewer Environment v3.0";

/// Reads the settings of a SceneViewer environment file.
///
/// # Errors
/// [`LowerError::NotAnEnvFile`] when the first node is not the `Label` "SoSceneViewer
/// Environment v3.0" that SceneViewer requires.
pub fn read_env(doc: &Document) -> Result<EnvFile, LowerError> {
    let views: Vec<(View, Kind)> = doc
        .roots
        .iter()
        .filter_map(|&id| match resolve(doc, id) {
            Resolved::Node(v, k) => Some((v, k)),
            _ => None,
        })
        .collect();
    let label_ok = views.first().is_some_and(|(v, _)| {
        v.class == "Label"
            && matches!(v.value("label"),
                Some(Value::Name(s)) | Some(Value::String(s)) if s.as_str() == Some(LABEL))
    });
    if !label_ok {
        return Err(LowerError::NotAnEnvFile {
            reason: format!("the file must start with Label {{ label \"{LABEL}\" }}"),
        });
    }
    let mut env = EnvFile::default();
    let last = views.len() - 1;
    for (i, (v, kind)) in views.iter().enumerate().skip(1) {
        match kind {
            Kind::Camera if env.camera.is_none() => env.camera = Some(camera(v, DMat4::IDENTITY).0),
            Kind::Environment if env.environment.is_none() => {
                env.environment = Some(environment(v))
            }
            Kind::Group if env.lights.is_empty() => {
                for &entry in &v.node.children {
                    collect_lights(doc, entry, &mut env.lights, 0);
                }
            }
            Kind::DirectionalLight if i == last => {
                env.headlight = light(v, Kind::DirectionalLight, DMat4::IDENTITY)
            }
            _ => {}
        }
    }
    Ok(env)
}

/// The lights of one light-group entry: a Switch (on when whichChild selects its light) or a
/// bare light.
fn collect_lights(doc: &Document, id: NodeId, out: &mut Vec<Light>, depth: usize) {
    if depth > 4 {
        return;
    }
    let Resolved::Node(v, kind) = resolve(doc, id) else {
        return;
    };
    match kind {
        Kind::Switch => {
            let w = super::budget::which_child(&v);
            let chosen: Vec<NodeId> = match w {
                -3 => v.node.children.clone(),
                w if w >= 0 => v
                    .node
                    .children
                    .get(w as usize)
                    .copied()
                    .into_iter()
                    .collect(),
                _ => Vec::new(),
            };
            for c in chosen {
                collect_lights(doc, c, out, depth + 1);
            }
        }
        Kind::Group | Kind::Separator => {
            for &c in &v.node.children {
                collect_lights(doc, c, out, depth + 1);
            }
        }
        Kind::DirectionalLight | Kind::PointLight | Kind::SpotLight => {
            out.extend(light(&v, kind, DMat4::IDENTITY));
        }
        _ => {}
    }
}
