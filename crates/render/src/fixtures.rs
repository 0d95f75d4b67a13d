//! Seeded test scenes and numbers shared by the trace bench (`benches/trace.rs`), the
//! comparison tool `trace_dump` (ivray's examples) and the tests, so that the bench's mesh and
//! rays are one definition wherever they are dumped or traced. Not part of the renderer's
//! interface (hidden from its documentation).

use glam::Vec3;

use crate::ray::Ray;
use crate::scene::Mesh;

/// SplitMix64 (Steele, Lea, Flood 2014): a small seeded generator, so that generated meshes
/// and rays are the same on every machine and a failing test reproduces.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 24 bits.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Each component uniform in [lo, hi), x first.
    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        let x = self.range(lo, hi);
        let y = self.range(lo, hi);
        let z = self.range(lo, hi);
        Vec3::new(x, y, z)
    }
}

/// The trace bench's mesh: a unit sphere with `lat` rings and `2·lat` segments (about
/// 4·lat² triangles), radially displaced by a seeded sum of sines so that the BVH sees an
/// irregular surface. `lat` ≥ 2.
pub fn displaced_sphere(lat: u32) -> Mesh {
    let lat = lat.max(2);
    let lon = 2 * lat;
    let mut rng = SplitMix64(0x1_5EED);
    let waves: Vec<(Vec3, f32, f32)> = (0..12)
        .map(|k| {
            let (x, y, z) = (rng.unit(), rng.unit(), rng.unit());
            let d = Vec3::new(x - 0.5, y - 0.5, z - 0.5).normalize_or(Vec3::X);
            let freq = 2.0 + 6.0 * k as f32;
            (
                d * freq,
                std::f32::consts::TAU * rng.unit(),
                0.08 / (1.0 + k as f32),
            )
        })
        .collect();
    let displace = |p: Vec3| {
        let r = 1.0
            + waves
                .iter()
                .map(|&(f, ph, a)| a * (f.dot(p) + ph).sin())
                .sum::<f32>();
        p * r
    };
    let mut m = Mesh::default();
    // Pole vertices 0 (north) and 1 (south), then rings 1..lat−1 of `lon` vertices.
    m.positions.push(displace(Vec3::Y));
    m.positions.push(displace(Vec3::NEG_Y));
    for i in 1..lat {
        let theta = std::f32::consts::PI * i as f32 / lat as f32;
        for j in 0..lon {
            let phi = 2.0 * std::f32::consts::PI * j as f32 / lon as f32;
            let p = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            );
            m.positions.push(displace(p));
        }
    }
    let v = |i: u32, j: u32| 2 + (i - 1) * lon + (j % lon);
    for j in 0..lon {
        m.triangles.push([0, v(1, j), v(1, j + 1)]);
        m.triangles.push([1, v(lat - 1, j + 1), v(lat - 1, j)]);
    }
    for i in 1..lat - 1 {
        for j in 0..lon {
            m.triangles.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            m.triangles.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
        }
    }
    m
}

/// The trace bench's camera rays: a pinhole at (0, 0.3, 3.2) looking at the origin, 40°
/// vertical field of view, one ray through each pixel centre of a `w`×`h` image, in 16×16
/// tiles (the order the renderer traces them), rows within a tile.
pub fn sphere_view_rays(w: u32, h: u32) -> Vec<Ray> {
    const TILE: u32 = 16;
    let eye = Vec3::new(0.0, 0.3, 3.2);
    let fwd = (-eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let half = (20f32).to_radians().tan();
    let aspect = w as f32 / h.max(1) as f32;
    let mut rays = Vec::with_capacity(w as usize * h as usize);
    for ty in (0..h).step_by(TILE as usize) {
        for tx in (0..w).step_by(TILE as usize) {
            for y in ty..(ty + TILE).min(h) {
                for x in tx..(tx + TILE).min(w) {
                    let sx = (2.0 * (x as f32 + 0.5) / w as f32 - 1.0) * half * aspect;
                    let sy = (1.0 - 2.0 * (y as f32 + 0.5) / h as f32) * half;
                    rays.push(Ray::new(eye, (fwd + sx * right + sy * up).normalize()));
                }
            }
        }
    }
    rays
}
