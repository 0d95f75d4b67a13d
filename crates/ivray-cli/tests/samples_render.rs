//! Every sample model under /usr/share/inventor/data/models renders at 512×512 through the
//! library (`ivray::prepare_file` then `render::render`, as `ivray render` does), without an
//! error, and shows something: some pixel differs from the background and more than 0.5 % of
//! the pixels are covered by a surface (the id AOV). The three SceneViewer `.env` files are
//! rendered with their scenes too.
//!
//! Speed: the models render in parallel, one per core, each with one render thread, at the
//! full 512×512 in the test profile (opt-level 1). Measured on 2 cores, with other builds
//! running beside it: 8.1 s for the 100 renders, the slowest (chesschairs with its env file)
//! 0.44 s. That is well inside the one-minute budget, so neither a smaller size nor a
//! release build is needed.
//!
//! The models folder is installed by CI (inventor-data); without it this test fails loudly.

use ivray::render::{self, Aovs, RenderSettings, SamplerKind, Shading};
use ivray::{CameraOverride, PrepareOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MODELS: &str = "/usr/share/inventor/data/models";
const SIZE: u32 = 512;
/// Smallest fraction of the pixels a sample must cover.
const MIN_COVERAGE: f64 = 0.005;

/// One render to do.
struct Job {
    /// Shown in messages: the model's path under MODELS, plus `+env` for the env variants.
    name: String,
    scene: PathBuf,
    env: Option<PathBuf>,
    /// The File include of chesschairs leaves the scene's folder (spec §4.2.6).
    allow_outside_includes: bool,
    /// A camera orbit for models that the default view sees exactly edge-on.
    elevation: Option<f32>,
}

/// What a render showed.
struct Outcome {
    name: String,
    result: Result<Shown, String>,
    time: Duration,
}

struct Shown {
    coverage: f64,
    differs_from_background: bool,
    /// The reader's and the lowering's warnings (unsupported nodes and the like).
    warnings: Vec<String>,
}

fn models_dir() -> PathBuf {
    let dir = PathBuf::from(MODELS);
    assert!(
        dir.is_dir(),
        "the sample models are missing: {MODELS} does not exist; install them \
         (apt-get install inventor-data) — this test must not pass without them"
    );
    dir
}

fn find_iv(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries =
        std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()));
    for entry in entries {
        let path = entry
            .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
            .path();
        if path.is_dir() {
            find_iv(&path, out);
        } else if path.extension().is_some_and(|e| e == "iv") {
            out.push(path);
        }
    }
}

fn jobs(models: &Path) -> Vec<Job> {
    let mut files = Vec::new();
    find_iv(models, &mut files);
    files.sort();
    assert_eq!(
        files.len(),
        97,
        "expected the 97 sample .iv files of inventor-data under {MODELS}"
    );
    let mut jobs: Vec<Job> = files
        .into_iter()
        .map(|scene| {
            let name = scene
                .strip_prefix(models)
                .unwrap_or(&scene)
                .display()
                .to_string();
            Job {
                allow_outside_includes: name == "scenes/chesschairs.iv",
                // A flat 10×10 grid in the plane y = 0: the default camera looks along it, so
                // it covers no pixel (as in SGI's viewer); seen from 30° above it fills the
                // view.
                elevation: (name == "simple/10by10.iv").then_some(30.0),
                name,
                scene,
                env: None,
            }
        })
        .collect();
    for env in ["chesschairs", "glider", "stagedancers"] {
        let scenes = models.join("scenes");
        jobs.push(Job {
            name: format!("scenes/{env}.iv+env"),
            scene: scenes.join(format!("{env}.iv")),
            env: Some(scenes.join(format!("{env}.env"))),
            allow_outside_includes: env == "chesschairs",
            elevation: None,
        });
    }
    jobs
}

fn render_job(job: &Job) -> Result<Shown, String> {
    let mut opts = PrepareOptions {
        env: job.env.clone(),
        camera: CameraOverride {
            elevation: job.elevation,
            ..CameraOverride::default()
        },
        ..PrepareOptions::default()
    };
    opts.read.allow_outside_includes = job.allow_outside_includes;
    let prepared = ivray::prepare_file(&job.scene, &opts, 1.0).map_err(|e| e.to_string())?;
    let background = [0.0f32; 3];
    let settings = RenderSettings {
        width: SIZE,
        height: SIZE,
        spp: 1,
        sampler: SamplerKind::Regular,
        threads: Some(1),
        shading: Shading::Phong,
        aovs: Aovs {
            id: true,
            ..Aovs::default()
        },
        ..RenderSettings::default()
    };
    let frame = render::render(&prepared.scene, &prepared.camera, &settings, &|_| {})
        .map_err(|e| e.to_string())?;
    let ids = frame.id.as_deref().ok_or("the id AOV is missing")?;
    let covered = ids.iter().filter(|&&id| id >= 0).count();
    Ok(Shown {
        coverage: covered as f64 / ids.len() as f64,
        differs_from_background: frame.color.iter().any(|c| *c != background),
        warnings: prepared.warnings,
    })
}

#[test]
fn every_sample_renders_and_is_not_blank() {
    let models = models_dir();
    let jobs = jobs(&models);
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let outcomes = Mutex::new(Vec::new());
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { break };
                let t = Instant::now();
                // A panic inside a render is a failure of that model, not of the whole run.
                let result = std::panic::catch_unwind(|| render_job(job)).unwrap_or_else(|p| {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    Err(format!("panicked: {msg}"))
                });
                let outcome = Outcome {
                    name: job.name.clone(),
                    result,
                    time: t.elapsed(),
                };
                outcomes
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(outcome);
            });
        }
    });
    let mut outcomes = outcomes.into_inner().unwrap_or_else(|e| e.into_inner());
    outcomes.sort_by(|a, b| a.name.cmp(&b.name));
    assert_eq!(outcomes.len(), jobs.len(), "every job reports");

    let mut failures = Vec::new();
    for o in &outcomes {
        match &o.result {
            Ok(shown) => {
                println!(
                    "{:<34} {:6.1} % covered  {:5.2} s",
                    o.name,
                    100.0 * shown.coverage,
                    o.time.as_secs_f64()
                );
                if !shown.differs_from_background {
                    failures.push(format!("{}: every pixel is the background", o.name));
                } else if shown.coverage <= MIN_COVERAGE {
                    failures.push(format!(
                        "{}: only {:.2} % of the pixels are covered (need > {:.1} %)",
                        o.name,
                        100.0 * shown.coverage,
                        100.0 * MIN_COVERAGE
                    ));
                }
            }
            Err(e) => failures.push(format!("{}: {e}", o.name)),
        }
    }
    let slowest = outcomes.iter().max_by_key(|o| o.time);
    println!(
        "{} renders at {SIZE}×{SIZE} on {workers} threads in {:.1} s (slowest: {} {:.2} s)",
        outcomes.len(),
        start.elapsed().as_secs_f64(),
        slowest.map_or("-", |o| o.name.as_str()),
        slowest.map_or(0.0, |o| o.time.as_secs_f64())
    );
    assert!(
        failures.is_empty(),
        "{} of {} sample renders failed:\n{}",
        failures.len(),
        outcomes.len(),
        failures.join("\n")
    );
}

/// Every scene in examples/ renders without a warning and shows something too (they need no
/// installed data).
#[test]
fn every_example_renders_and_is_not_blank() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "iv"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 6,
        "expected the example scenes in {}",
        dir.display()
    );
    let mut failures = Vec::new();
    for scene in files {
        let job = Job {
            name: scene.display().to_string(),
            scene,
            env: None,
            allow_outside_includes: false,
            elevation: None,
        };
        match render_job(&job) {
            Ok(shown) if !shown.warnings.is_empty() => {
                failures.push(format!("{}: warnings {:?}", job.name, shown.warnings));
            }
            Ok(shown) if shown.differs_from_background && shown.coverage > MIN_COVERAGE => {}
            Ok(shown) => failures.push(format!(
                "{}: blank ({:.2} % covered)",
                job.name,
                100.0 * shown.coverage
            )),
            Err(e) => failures.push(format!("{}: {e}", job.name)),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
