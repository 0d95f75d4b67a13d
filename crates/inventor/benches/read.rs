//! Read speed and memory of the reader on the three largest samples, binary and ASCII, against
//! SGI's own reader (`ivinfo`, a whole process) on the same files.
//!
//! Run with `cargo bench -p inventor --bench read`. Needs Debian `inventor-data` and
//! `inventor-clients`; the figures are recorded in BENCHMARKS.md.
//!
//! - Ours: `read_file` (file read, header, decode, includes) repeated, median time.
//! - SGI: `ivinfo FILE > /dev/null` as a whole process, and its read time: the median over
//!   paired runs of `ivinfo FILE` minus `ivinfo` on a 53-byte file run just before it (process
//!   start, shared-library loading, `SoDB::init`); `true` is timed too, to show what a bare
//!   process costs.
//! - Memory: our Document's heap (sum of the capacities it owns) and the peak resident set
//!   growth during one read (VmHWM − VmRSS, in a fresh process per file), both against the
//!   decoded size of the file and its includes; SGI's peak RSS from `/usr/bin/time`
//!   against its tiny-file baseline, where that tool exists.

use inventor::{Document, Name, ReadOptions, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs of SGI's reader per file (whole processes, so noisier than our in-process reads).
const SGI_RUNS: usize = 21;
const MODELS: &str = "/usr/share/inventor/data/models";
const FILES: &[&str] = &[
    "geography/earth.iv",
    "scenes/chesschairs.iv",
    "robots/robotcop.iv",
];

fn median(mut xs: Vec<Duration>) -> Duration {
    xs.sort();
    xs[xs.len() / 2]
}

/// Median wall time of a whole process, its stdout thrown away.
fn time_process(program: &str, args: &[&Path], runs: usize) -> Duration {
    let times = (0..runs)
        .map(|_| {
            let start = Instant::now();
            let status = Command::new(program)
                .args(args)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .unwrap_or_else(|e| panic!("cannot run {program}: {e}"));
            assert!(status.success(), "{program} {args:?} failed");
            start.elapsed()
        })
        .collect();
    median(times)
}

/// Peak resident set of a process in KiB, via `/usr/bin/time -f %M`, if that tool exists.
fn process_peak_kib(program: &str, file: &Path) -> Option<u64> {
    let out = Command::new("/usr/bin/time")
        .args(["-f", "%M", program])
        .arg(file)
        .stdout(Stdio::null())
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .last()?
        .trim()
        .parse()
        .ok()
}

/// A `/proc/self/status` value in KiB (`VmRSS`, `VmHWM`).
fn proc_status_kib(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Heap bytes owned by a value, beyond its own size.
fn value_heap(v: &Value) -> usize {
    use std::mem::size_of;
    // Names borrowed from the class table own nothing.
    fn names(v: &Vec<Name>) -> usize {
        v.capacity() * size_of::<Name>() + v.iter().map(Name::heap_size).sum::<usize>()
    }
    match v {
        Value::Enum(s) => s.heap_size(),
        Value::BitMask(v) => names(v),
        Value::String(s) | Value::Name(s) => s.0.capacity(),
        Value::Image(i) => i.pixels.capacity(),
        Value::MBool(v) => v.capacity(),
        Value::MInt32(v) => v.capacity() * 4,
        Value::MUInt32(v) => v.capacity() * 4,
        Value::MFloat(v) => v.capacity() * 4,
        Value::MTime(v) => v.capacity() * 8,
        Value::MVec2(v) => v.capacity() * 8,
        Value::MVec3(v) | Value::MColor(v) => v.capacity() * 12,
        Value::MVec4(v) | Value::MRotation(v) | Value::MPlane(v) => v.capacity() * 16,
        Value::MMatrix(v) => v.capacity() * 64,
        Value::MEnum(v) => names(v),
        Value::MBitMask(v) => {
            v.capacity() * size_of::<Vec<Name>>() + v.iter().map(names).sum::<usize>()
        }
        Value::MString(v) | Value::MName(v) => {
            v.capacity() * size_of::<inventor::IvString>()
                + v.iter().map(|s| s.0.capacity()).sum::<usize>()
        }
        Value::MNode(v) => v.capacity() * size_of::<Option<inventor::NodeId>>(),
        _ => 0,
    }
}

/// Heap bytes a Document owns: the sum of the capacities of its vectors and strings.
fn document_heap(doc: &Document) -> usize {
    use std::mem::size_of;
    let mut total = doc.nodes.capacity() * size_of::<inventor::Node>()
        + doc.roots.capacity() * size_of::<inventor::NodeId>()
        + doc.sources.capacity() * size_of::<inventor::Source>()
        + doc.warnings.capacity() * size_of::<inventor::Warning>();
    for n in &doc.nodes {
        total += n.class.heap_size()
            + n.def_name.as_ref().map_or(0, String::capacity)
            + n.fields.capacity() * size_of::<inventor::Field>()
            + n.children.capacity() * size_of::<inventor::NodeId>();
        for f in &n.fields {
            total += f.name.heap_size()
                + value_heap(&f.value)
                + f.connection.as_ref().map_or(0, |c| {
                    size_of::<inventor::Connection>() + c.output.capacity()
                });
        }
        if let Some(e) = &n.extension {
            total += size_of::<inventor::Extension>()
                + (e.declarations.capacity() + e.outputs.capacity())
                    * size_of::<(inventor::FieldType, String)>();
        }
    }
    for s in &doc.sources {
        total += s.header.text.capacity() + s.path.as_ref().map_or(0, |p| p.as_os_str().len());
    }
    total
}

struct Case {
    label: String,
    path: PathBuf,
}

/// Prepares the scratch folder: a copy of chesschairs whose absolute IRIX include points, via a
/// symlink of the same length (spec Appendix B), at the models folder, and the `ivcat` ASCII
/// form of each file.
fn prepare(models: &Path, work: &Path) -> (Vec<Case>, PathBuf) {
    std::fs::create_dir_all(work).expect("create the scratch folder");
    // "/tmp/ivb" + 14 digits = 22 bytes, + "/" = 23, the length of the IRIX prefix.
    let link = PathBuf::from(format!("/tmp/ivb{:014}", std::process::id()));
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(models, &link).expect("symlink in /tmp");
    let mut cases = Vec::new();
    for rel in FILES {
        let original = models.join(rel);
        let name = Path::new(rel).file_name().expect("a file name");
        let binary = if rel.ends_with("chesschairs.iv") {
            const IRIX: &[u8] = b"/usr/share/data/models/";
            let mut bytes = std::fs::read(&original).expect("read chesschairs");
            let at = bytes
                .windows(IRIX.len())
                .position(|w| w == IRIX)
                .expect("chesschairs names the IRIX path");
            bytes[at..at + IRIX.len()].copy_from_slice(format!("{}/", link.display()).as_bytes());
            let patched = work.join(name);
            std::fs::write(&patched, bytes).expect("write patched chesschairs");
            patched
        } else {
            original.clone()
        };
        let dir = binary.parent().expect("a folder");
        let ascii_text = Command::new("ivcat")
            .arg(&binary)
            .current_dir(dir)
            .output()
            .unwrap_or_else(|e| {
                panic!("cannot run ivcat ({e}): sudo apt-get install -y inventor-clients")
            });
        assert!(
            ascii_text.status.success(),
            "ivcat {} failed",
            binary.display()
        );
        let ascii = work.join(format!("{}.ascii.iv", name.to_string_lossy()));
        std::fs::write(&ascii, ascii_text.stdout).expect("write the ASCII form");
        cases.push(Case {
            label: format!("{rel} (binary)"),
            path: binary,
        });
        cases.push(Case {
            label: format!("{rel} (ascii)"),
            path: ascii,
        });
    }
    (cases, link)
}

/// SGI's reader timed inside one process: `SoDB::readAll` on the file, repeated, median
/// seconds printed. Built at bench time with g++ against Debian's `libInventor.so.1` (package
/// `libinventor1`, which `inventor-clients` pulls in); when that fails the whole-process
/// figures still stand.
const SGI_PROBE_CPP: &str = r#"// Times SGI Open Inventor's reader in-process: SoDB::readAll on one file, repeated.
// Declares the few SGI entry points it calls itself (no headers needed: the Inventor headers
// on a Debian machine may be Coin's, whose classes have other layouts). SoInput is built in a
// buffer far larger than SGI's object, so its real size does not matter.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <vector>
class SoInput {
  public:
    SoInput();
    ~SoInput();
    int openFile(const char *name, int okIfNotFound);
};
class SoBase {
  public:
    void ref() const;
    void unref() const;
};
class SoSeparator : public SoBase {};
class SoDB {
  public:
    static void init();
    static SoSeparator *readAll(SoInput *in);
};
int main(int argc, char **argv) {
    if (argc < 3) return 64;
    SoDB::init();
    int reps = atoi(argv[2]);
    std::vector<double> t;
    alignas(64) static unsigned char storage[1 << 16];
    for (int i = 0; i < reps; i++) {
        auto s = std::chrono::steady_clock::now();
        SoInput *in = new (storage) SoInput;
        if (!in->openFile(argv[1], 0)) return 1;
        SoSeparator *root = SoDB::readAll(in);
        if (!root) return 2;
        root->ref();
        auto e = std::chrono::steady_clock::now();
        in->~SoInput();
        root->unref();
        t.push_back(std::chrono::duration<double>(e - s).count());
    }
    std::sort(t.begin(), t.end());
    printf("%.9f\n", t[t.size() / 2]);
    return 0;
}
"#;

/// Compiles [`SGI_PROBE_CPP`] into `work`; `None` (with the reason) when it cannot be built.
fn build_sgi_probe(work: &Path) -> Result<PathBuf, String> {
    let src = work.join("sgi_probe.cpp");
    let exe = work.join("sgi_probe");
    std::fs::write(&src, SGI_PROBE_CPP).map_err(|e| e.to_string())?;
    let lib = [
        "/usr/lib/libInventor.so.1",
        "/usr/lib/x86_64-linux-gnu/libInventor.so.1",
    ]
    .into_iter()
    .find(|l| Path::new(l).exists())
    .ok_or("libInventor.so.1 not found")?;
    let out = Command::new("g++")
        .args(["-O2", "-w"])
        .arg(&src)
        .arg(lib)
        .arg("-o")
        .arg(&exe)
        .output()
        .map_err(|e| format!("g++: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("g++ failed: {}", err.lines().next().unwrap_or("")));
    }
    Ok(exe)
}

/// Median in-process SGI read time of `path` (run in its folder, for relative includes).
fn sgi_in_process(probe: &Path, path: &Path, reps: usize) -> Option<Duration> {
    let out = Command::new(probe)
        .arg(path)
        .arg(reps.to_string())
        .current_dir(path.parent()?)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let secs: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().ok()?;
    Some(Duration::from_secs_f64(secs))
}

/// Environment variable that turns this binary into the memory probe: read the file it names
/// once and print `VmRSS-before VmHWM-after` in KiB. A fresh process per file, so that memory
/// freed by earlier reads (and reused by the allocator) does not hide this read's peak.
const PEAK_PROBE: &str = "IVRAY_BENCH_PEAK_PROBE";

fn probe(path: &Path) {
    let opts = ReadOptions {
        allow_outside_includes: true,
        ..ReadOptions::default()
    };
    let before = proc_status_kib("VmRSS").unwrap_or(0);
    let doc = inventor::read_file(path, &opts)
        .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.report()));
    let peak = proc_status_kib("VmHWM").unwrap_or(0);
    std::hint::black_box(&doc);
    println!("{before} {peak}");
}

/// Peak resident-set growth in bytes of one read of `path`, in a fresh process.
fn read_peak_growth(path: &Path) -> Option<usize> {
    let exe = std::env::current_exe().ok()?;
    let out = Command::new(exe).env(PEAK_PROBE, path).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut it = text.split_whitespace().map(|w| w.parse::<usize>().ok());
    let (before, peak) = (it.next()??, it.next()??);
    Some(peak.saturating_sub(before) * 1024)
}

fn main() {
    if let Some(path) = std::env::var_os(PEAK_PROBE) {
        probe(Path::new(&path));
        return;
    }
    let models = PathBuf::from(MODELS);
    if !models.join("geography/earth.iv").is_file() {
        panic!("SGI samples missing: sudo apt-get install -y inventor-data inventor-clients");
    }
    let work = std::env::temp_dir().join(format!("ivray-bench-{}", std::process::id()));
    let (cases, link) = prepare(&models, &work);
    let sgi_probe = build_sgi_probe(&work);
    let opts = ReadOptions {
        allow_outside_includes: true,
        ..ReadOptions::default()
    };
    let tiny = models.join("simple/cube.iv");
    let sgi_start = time_process("ivinfo", &[&tiny], SGI_RUNS);
    let bare = time_process("true", &[], SGI_RUNS);
    let sgi_tiny_kib = process_peak_kib("ivinfo", &tiny);
    println!(
        "process start: `true` {:.2} ms; `ivinfo` on a 53-byte file {:.2} ms",
        ms(bare),
        ms(sgi_start)
    );
    if let Err(why) = &sgi_probe {
        println!("SGI in-process probe not built ({why}): in-process columns are empty");
    }
    println!();
    println!(
        "| file | bytes | decoded | ours ms | MB/s | SGI in-process ms | ratio | SGI process ms \
         | SGI process - start ms | ratio | heap/decoded | peak/decoded | SGI peak/decoded |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for case in &cases {
        let file_size = std::fs::metadata(&case.path).expect("stat").len() as usize;
        let doc = inventor::read_file(&case.path, &opts)
            .unwrap_or_else(|e| panic!("{}: {}", case.path.display(), e.report()));
        let decoded: usize = doc.sources.iter().map(|s| s.size).sum();
        let heap = document_heap(&doc);
        drop(doc);
        let peak_growth = read_peak_growth(&case.path);
        // Ours: at least 5 reads and about a second.
        let mut times = Vec::new();
        let begin = Instant::now();
        while times.len() < 5 || (begin.elapsed() < Duration::from_secs(1) && times.len() < 200) {
            let start = Instant::now();
            let doc = inventor::read_file(&case.path, &opts).expect("read again");
            times.push(start.elapsed());
            std::hint::black_box(doc);
        }
        let ours = median(times);
        let sgi_in = sgi_probe
            .as_ref()
            .ok()
            .and_then(|p| sgi_in_process(p, &case.path, 50));
        // Paired runs: the tiny file right before each run of this file, so that drift in the
        // machine's load cancels out of the difference.
        let mut whole = Vec::new();
        let mut diffs = Vec::new();
        for _ in 0..SGI_RUNS {
            let start = time_process("ivinfo", &[&tiny], 1);
            let t = time_process("ivinfo", &[&case.path], 1);
            whole.push(t);
            diffs.push(t.saturating_sub(start));
        }
        let sgi = median(whole);
        let sgi_read = median(diffs);
        let ratio = |sgi: Duration| sgi.as_secs_f64() / ours.as_secs_f64();
        let per_decoded = |b: Option<usize>| {
            b.map_or("-".to_string(), |b| {
                format!("{:.2}", b as f64 / decoded as f64)
            })
        };
        let sgi_peak = match (sgi_tiny_kib, process_peak_kib("ivinfo", &case.path)) {
            (Some(base), Some(kib)) => Some(kib.saturating_sub(base) as usize * 1024),
            _ => None,
        };
        println!(
            "| {} | {} | {} | {:.3} | {:.0} | {} | {} | {:.2} | {:.2} | {:.1}x | {:.2} | {} | {} |",
            case.label,
            file_size,
            decoded,
            ms(ours),
            decoded as f64 / 1e6 / ours.as_secs_f64(),
            sgi_in.map_or("-".to_string(), |t| format!("{:.3}", ms(t))),
            sgi_in.map_or("-".to_string(), |t| format!("{:.1}x", ratio(t))),
            ms(sgi),
            ms(sgi_read),
            ratio(sgi_read),
            heap as f64 / decoded as f64,
            per_decoded(peak_growth),
            per_decoded(sgi_peak),
        );
    }
    println!();
    println!(
        "ours = median `inventor::read_file` (file read + decode + includes); MB/s = decoded \
         bytes (file + includes) / ours; SGI in-process = median `SoDB::readAll` in one process; \
         SGI process = median `ivinfo FILE` run; SGI process - start = median of (`ivinfo FILE` \
         - `ivinfo` on a 53-byte file run just before it); ratio = SGI / ours; heap = the \
         Document's owned capacities; peak = peak RSS growth during one read in a fresh process \
         (input bytes included); SGI peak = `ivinfo` max RSS minus its tiny-file max RSS"
    );
    let _ = std::fs::remove_file(&link);
    let _ = std::fs::remove_dir_all(&work);
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
