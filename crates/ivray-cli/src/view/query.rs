//! The render endpoint's query string: parsed, checked and bounded before anything renders, so
//! that a bad request costs a 400 with a message and never a panic or a huge allocation.

use glam::Vec3;
use ivray::render::Shading;

/// The widest or tallest image the endpoint renders.
pub const MAX_SIDE: u32 = 4096;
/// The most samples per pixel the endpoint renders.
pub const MAX_SPP: u32 = 1024;
/// The most samples (pixels × spp) of one request: 2²⁶, e.g. 256×256 at 1024 spp or 4096×4096
/// at 4. One render holds the server for its whole length, so this bounds the wait too.
pub const MAX_SAMPLES: u64 = 1 << 26;

/// The shading models the viewer offers: `ivray render -s`'s names and one-letter aliases.
pub const SHADINGS: [(&str, &str, Shading); 6] = [
    ("phong", "p", Shading::Phong),
    ("raytrace", "r", Shading::Raytrace),
    ("flat", "f", Shading::Flat),
    ("normal", "n", Shading::Normal),
    ("ambient", "a", Shading::Ambient),
    ("depth", "d", Shading::Depth),
];

/// The names of the query parameters, as the error for an unknown one lists them.
const PARAMS: &str = "width, height, spp, shading, eye, look-at, up, fov";

/// A camera asked for by the page: what `ivray render --eye --look-at --up --fov` take.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ViewCamera {
    pub eye: Option<Vec3>,
    pub look_at: Option<Vec3>,
    pub up: Option<Vec3>,
    pub fov_deg: Option<f32>,
}

/// One checked render request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderQuery {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub shading: Shading,
    /// The camera; all `None` means the camera `ivray render` would use.
    pub camera: ViewCamera,
}

/// Parses the query string of `/render` (the part after `?`, maybe empty).
///
/// # Errors
/// A message naming the parameter and what it should have been: a missing width or height, a
/// size or sample count out of bounds, an unknown shading, a malformed or non-finite vector,
/// a field of view outside (0, 180), a parameter given twice or not known.
pub fn parse_render_query(query: &str) -> Result<RenderQuery, String> {
    let mut width = None;
    let mut height = None;
    let mut spp = None;
    let mut shading = None;
    let mut camera = ViewCamera::default();
    let mut seen: Vec<String> = Vec::new();
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
        let key = percent_decode(key)?;
        let value = percent_decode(value)?;
        if seen.contains(&key) {
            return Err(format!("parameter `{key}` is given twice"));
        }
        match key.as_str() {
            "width" => width = Some(parse_side("width", &value)?),
            "height" => height = Some(parse_side("height", &value)?),
            "spp" => spp = Some(parse_spp(&value)?),
            "shading" => shading = Some(parse_shading(&value)?),
            "eye" => camera.eye = Some(parse_vec3("eye", &value)?),
            "look-at" => camera.look_at = Some(parse_vec3("look-at", &value)?),
            "up" => camera.up = Some(parse_vec3("up", &value)?),
            "fov" => camera.fov_deg = Some(parse_fov(&value)?),
            _ => {
                return Err(format!(
                    "unknown parameter `{}`: expected {PARAMS}",
                    clip(&key)
                ))
            }
        }
        seen.push(key);
    }
    let width = width.ok_or("missing parameter `width` (pixels, 1 to 4096)")?;
    let height = height.ok_or("missing parameter `height` (pixels, 1 to 4096)")?;
    let spp = spp.unwrap_or(1);
    if camera.eye.is_none() && (camera.look_at.is_some() || camera.up.is_some()) {
        return Err("`look-at` and `up` need `eye` (as ivray render's --eye)".into());
    }
    let samples = u64::from(width) * u64::from(height) * u64::from(spp);
    if samples > MAX_SAMPLES {
        return Err(format!(
            "{width}×{height} at {spp} spp is {samples} samples, more than the limit of {MAX_SAMPLES}: ask for fewer pixels or samples"
        ));
    }
    Ok(RenderQuery {
        width,
        height,
        spp,
        shading: shading.unwrap_or(Shading::Phong),
        camera,
    })
}

/// At most 40 characters of a value quoted in an error, so that a huge parameter does not
/// make a huge message.
fn clip(s: &str) -> String {
    if s.chars().count() <= 40 {
        s.to_string()
    } else {
        let head: String = s.chars().take(40).collect();
        format!("{head}…")
    }
}

fn parse_side(name: &str, value: &str) -> Result<u32, String> {
    match value.trim().parse::<u32>() {
        Ok(n) if (1..=MAX_SIDE).contains(&n) => Ok(n),
        _ => Err(format!(
            "`{name}` must be a whole number of pixels from 1 to {MAX_SIDE}, found `{}`",
            clip(value)
        )),
    }
}

fn parse_spp(value: &str) -> Result<u32, String> {
    match value.trim().parse::<u32>() {
        Ok(n) if (1..=MAX_SPP).contains(&n) => Ok(n),
        _ => Err(format!(
            "`spp` must be a whole number of samples per pixel from 1 to {MAX_SPP}, found `{}`",
            clip(value)
        )),
    }
}

fn parse_shading(value: &str) -> Result<Shading, String> {
    SHADINGS
        .iter()
        .find(|(name, alias, _)| value == *name || value == *alias)
        .map(|(_, _, s)| *s)
        .ok_or_else(|| {
            let names: Vec<&str> = SHADINGS.iter().map(|(n, _, _)| *n).collect();
            format!(
                "unknown shading `{}`: expected {}",
                clip(value),
                names.join(", ")
            )
        })
}

fn parse_vec3(name: &str, value: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = value.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("`{name}` must be X,Y,Z, found `{}`", clip(value)));
    }
    let mut v = [0.0f32; 3];
    for (slot, part) in v.iter_mut().zip(&parts) {
        match part.trim().parse::<f32>() {
            Ok(x) if x.is_finite() => *slot = x,
            _ => {
                return Err(format!(
                    "`{name}` must be three finite numbers X,Y,Z, found `{}`",
                    clip(value)
                ))
            }
        }
    }
    Ok(Vec3::from(v))
}

fn parse_fov(value: &str) -> Result<f32, String> {
    match value.trim().parse::<f32>() {
        Ok(f) if f > 0.0 && f < 180.0 => Ok(f),
        _ => Err(format!(
            "`fov` must be degrees strictly between 0 and 180, found `{}`",
            clip(value)
        )),
    }
}

/// Decodes `%XX` escapes and `+` (a space in form encoding).
///
/// # Errors
/// A `%` not followed by two hex digits, or bytes that are not UTF-8.
pub fn percent_decode(s: &str) -> Result<String, String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while let Some(&b) = bytes.get(i) {
        match b {
            b'%' => {
                let hex = bytes
                    .get(i + 1..i + 3)
                    // from_str_radix alone would take a sign (`%+1`).
                    .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or_else(|| format!("bad %-escape in `{}`", clip(s)))?;
                out.push(hex);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            _ => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| format!("`{}` is not UTF-8 once decoded", clip(s)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_query_parses() {
        let q = parse_render_query(
            "width=320&height=240&spp=16&shading=r&eye=1%2C2%2C3&look-at=0,0,0&up=0,1,0&fov=30",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((q.width, q.height, q.spp), (320, 240, 16));
        assert_eq!(q.shading, Shading::Raytrace);
        assert_eq!(q.camera.eye, Some(Vec3::new(1.0, 2.0, 3.0)));
        assert_eq!(q.camera.look_at, Some(Vec3::ZERO));
        assert_eq!(q.camera.up, Some(Vec3::Y));
        assert_eq!(q.camera.fov_deg, Some(30.0));
    }

    #[test]
    fn defaults_are_one_sample_phong_and_the_initial_camera() {
        let q = parse_render_query("width=8&height=4").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((q.spp, q.shading), (1, Shading::Phong));
        assert_eq!(q.camera, ViewCamera::default());
    }

    #[test]
    fn bad_queries_name_what_was_expected() {
        let cases = [
            ("", "missing parameter `width`"),
            ("width=8", "missing parameter `height`"),
            ("width=0&height=8", "`width` must be a whole number"),
            ("width=4097&height=8", "from 1 to 4096"),
            ("width=-3&height=8", "`width`"),
            ("width=8&height=99999999999999999999", "`height`"),
            ("width=8&height=8&spp=0", "`spp`"),
            ("width=8&height=8&spp=1025", "from 1 to 1024"),
            ("width=4096&height=4096&spp=1024", "more than the limit"),
            ("width=8&height=8&shading=gouraud", "unknown shading `gouraud`"),
            ("width=8&height=8&eye=1,2", "`eye` must be X,Y,Z"),
            ("width=8&height=8&eye=NaN,0,0", "finite numbers"),
            ("width=8&height=8&eye=inf,0,0", "finite numbers"),
            ("width=8&height=8&eye=1e39,0,0", "finite numbers"),
            ("width=8&height=8&fov=0", "`fov`"),
            ("width=8&height=8&fov=180", "`fov`"),
            ("width=8&height=8&fov=nan", "`fov`"),
            ("width=8&height=8&look-at=0,0,0", "need `eye`"),
            ("width=8&height=8&width=9", "given twice"),
            ("width=8&height=8&zoom=2", "unknown parameter `zoom`"),
            ("width=8&height=8&eye=%zz", "bad %-escape"),
            ("width=8&height=8&eye=%", "bad %-escape"),
            ("width=8&height=8&eye=%+1", "bad %-escape"),
            ("width=8&height=8&eye=%ff%fe,0,0", "not UTF-8"),
        ];
        for (query, expected) in cases {
            match parse_render_query(query) {
                Ok(q) => panic!("`{query}` parsed as {q:?}"),
                Err(e) => assert!(e.contains(expected), "`{query}`: `{e}` lacks `{expected}`"),
            }
        }
    }

    #[test]
    fn long_values_are_clipped_in_messages() {
        let long = "x".repeat(10_000);
        let e = parse_render_query(&format!("width={long}&height=8"))
            .err()
            .unwrap_or_default();
        assert!(e.len() < 200, "{e}");
    }

    #[test]
    fn every_shading_parses_by_its_name_and_its_alias() {
        for (name, alias, shading) in SHADINGS {
            assert_eq!(parse_shading(name), Ok(shading));
            assert_eq!(parse_shading(alias), Ok(shading));
        }
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%2Cb+c"), Ok("a,b c".to_string()));
        assert_eq!(percent_decode("%C3%A9"), Ok("é".to_string()));
    }
}
