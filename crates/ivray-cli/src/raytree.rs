//! The text of `ivray render --pixel X,Y`: one pixel's ray trees, indented by depth.

use ivray::render::{PixelTrace, RayKind, RenderSettings, TreeRay};
use std::fmt::Write;

fn v3(v: glam::Vec3) -> String {
    format!("({:.6}, {:.6}, {:.6})", v.x, v.y, v.z)
}

fn rgb(v: glam::Vec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

fn kind_name(k: RayKind) -> &'static str {
    match k {
        RayKind::Primary => "primary",
        RayKind::Reflected => "reflected",
        RayKind::Transmitted => "transmitted",
    }
}

/// Formats the trees of `traced` (pixel `pixel`): per sample, each ray with its children
/// below it. `label(instance)` names the node an instance came from.
pub fn format(
    traced: &PixelTrace,
    settings: &RenderSettings,
    pixel: (u32, u32),
    label: &dyn Fn(u32) -> String,
) -> String {
    let mut out = String::new();
    let c = &traced.counts;
    let _ = writeln!(
        out,
        "pixel {},{} of {}×{}: {} sample(s) ({:?}), max depth {}, min weight {}; colour {}",
        pixel.0,
        pixel.1,
        settings.width,
        settings.height,
        traced.samples.len(),
        settings.sampler,
        settings.max_depth,
        settings.min_weight,
        rgb(traced.color)
    );
    let _ = writeln!(
        out,
        "rays: {} primary, {} shadow, {} reflected, {} transmitted",
        c.primary, c.shadow, c.reflected, c.transmitted
    );
    if traced.samples.is_empty() {
        let _ = writeln!(
            out,
            "outside the camera's cropped viewport: no rays are traced"
        );
    }
    for (s, tree) in traced.samples.iter().enumerate() {
        let _ = writeln!(out, "sample {s}");
        // Each ray's children, in the order traced (the tree lists parents, not children).
        let mut children = vec![Vec::new(); tree.len()];
        let mut roots = Vec::new();
        for (i, r) in tree.iter().enumerate() {
            match r.parent.and_then(|p| children.get_mut(p)) {
                Some(list) => list.push(i),
                None => roots.push(i),
            }
        }
        for i in roots {
            write_ray(&mut out, tree, &children, i, 1, label);
        }
    }
    out
}

fn write_ray(
    out: &mut String,
    tree: &[TreeRay],
    children: &[Vec<usize>],
    i: usize,
    indent: usize,
    label: &dyn Fn(u32) -> String,
) {
    let Some(r) = tree.get(i) else { return };
    let pad = "  ".repeat(indent);
    let _ = writeln!(
        out,
        "{pad}{} ray, depth {}, weight {}: origin {} direction {}",
        kind_name(r.kind),
        r.depth,
        rgb(r.weight),
        v3(r.origin),
        v3(r.dir)
    );
    match &r.hit {
        None => {
            let _ = writeln!(out, "{pad}  miss: background {}", rgb(r.color));
        }
        Some(h) => {
            let _ = writeln!(
                out,
                "{pad}  hit {} (instance {}) at t {:.6}, point {}, normal facing the ray {}, {}",
                label(h.instance),
                h.instance,
                h.t,
                v3(h.p),
                v3(h.normal),
                if h.entering {
                    "front side"
                } else {
                    "back side"
                }
            );
            let shadows: Vec<String> = h
                .shadows
                .iter()
                .map(|s| {
                    let name = if s.light == 0 {
                        "headlight".to_string()
                    } else {
                        format!("light {}", s.light)
                    };
                    if s.behind {
                        return format!("{name} S=0 (behind the surface)");
                    }
                    match s.blocker {
                        Some((i, t)) => format!(
                            "{name} S={:.4} (first met {} at t {:.6})",
                            s.transmittance,
                            label(i),
                            t
                        ),
                        None => format!("{name} S={:.4}", s.transmittance),
                    }
                })
                .collect();
            let _ = writeln!(
                out,
                "{pad}  local {}; shadows: {}",
                rgb(h.local),
                if shadows.is_empty() {
                    "none (every light's term is zero here: the light is behind the normal used, or outside its spot cone)".to_string()
                } else {
                    shadows.join(", ")
                }
            );
            let _ = writeln!(
                out,
                "{pad}  k_r {}, τ {:.4}, η {:.4}{}",
                rgb(h.reflective),
                h.transparency,
                h.ior,
                if h.total_internal_reflection {
                    "; total internal reflection"
                } else {
                    ""
                }
            );
            for &j in children.get(i).into_iter().flatten() {
                write_ray(out, tree, children, j, indent + 1, label);
            }
            let _ = writeln!(out, "{pad}  returns {}", rgb(r.color));
        }
    }
}
