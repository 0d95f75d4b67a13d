//! Large arrays on 2 MiB pages where the operating system offers them.
//!
//! A big mesh's nodes and triangle packets are read at random by incoherent rays, and its
//! build makes per-primitive arrays of tens of megabytes. On 4 KiB pages a walk over a
//! 57 MB tree misses the TLB at most levels, and each page of a fresh array costs a page
//! fault; a 2 MiB page covers 512 of them. Linux gives anonymous memory 2 MiB pages only
//! where the program asks (`madvise(MADV_HUGEPAGE)`) unless the system is set to give them
//! everywhere (`/sys/kernel/mm/transparent_hugepage/enabled`, `madvise` on Debian by
//! default). Embree asks for its BVH; ivray asks for the arrays made here.
//!
//! Only the advice differs: the contents, the allocation and how it is freed are those of
//! a plain `Vec`, so a system without the feature (or another OS) gets the same arrays on
//! small pages.

/// The size of the pages asked for.
const HUGE_PAGE: usize = 2 << 20;

/// Arrays smaller than this are left on small pages: they hold at most one whole 2 MiB
/// page, and a small mesh's tree stays in the caches' reach anyway.
const MIN_BYTES: usize = 2 * HUGE_PAGE;

/// An empty `Vec` with room for `capacity` items whose whole 2 MiB pages are advised to be
/// backed by 2 MiB pages (Linux; elsewhere a plain `Vec::with_capacity`). Fill it with
/// `push`, `extend` or rayon's `collect_into_vec`, which keep the allocation when the
/// capacity suffices.
pub(crate) fn huge_vec<T>(capacity: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(capacity);
    advise(&mut v);
    v
}

/// Advises the unused capacity of `v`: only whole 2 MiB pages inside it (the advice works
/// page by page), and only when it is large.
#[cfg(target_os = "linux")]
fn advise<T>(v: &mut Vec<T>) {
    let spare = v.spare_capacity_mut();
    let bytes = std::mem::size_of_val(spare);
    if bytes < MIN_BYTES {
        return;
    }
    let start = spare.as_mut_ptr() as usize;
    let first = start.next_multiple_of(HUGE_PAGE);
    let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
    if end <= first {
        return;
    }
    let (addr, len) = (first as *mut libc::c_void, end - first);
    // SAFETY: `addr..addr + len` lies inside the spare capacity of `v`, memory this
    // allocation owns and that holds no initialised value. `MADV_HUGEPAGE` only changes how
    // the range is backed. `MADV_DONTNEED` drops pages the allocator may have reused from
    // freed memory (a fresh mapping has none), so that the fill's first touch faults the
    // range in again on 2 MiB pages; the spare capacity's contents are not ours to keep
    // (they read back as zeros, still uninitialised to Rust). Both are hints: a failure
    // (no transparent huge pages in this kernel) leaves the memory as it was, and is ignored.
    unsafe {
        libc::madvise(addr, len, libc::MADV_HUGEPAGE);
        libc::madvise(addr, len, libc::MADV_DONTNEED);
    }
}

#[cfg(not(target_os = "linux"))]
fn advise<T>(_: &mut Vec<T>) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_vecs_are_plain_vecs() {
        // Large (advised) and small (not): the same contents either way.
        for n in [0usize, 10, 3 << 20] {
            let mut v: Vec<u32> = huge_vec(n);
            assert!(v.capacity() >= n);
            v.extend((0..n as u32).map(|i| i.wrapping_mul(2_654_435_761)));
            assert_eq!(v.len(), n);
            assert!(v
                .iter()
                .enumerate()
                .all(|(i, &x)| x == (i as u32).wrapping_mul(2_654_435_761)));
        }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn large_vecs_are_advised_where_the_system_allows() {
        // Where the kernel offers transparent huge pages on request, a large array filled
        // after the advice is backed by them: the mapping holding it reports 2 MiB pages
        // (`AnonHugePages` of its entry in /proc/self/smaps, which other tests' threads do
        // not change). Where the setting is `never` or the kernel has no such pages there
        // is nothing to see, and the test says so rather than passing on nothing.
        let setting = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .unwrap_or_default();
        if !(setting.contains("[madvise]") || setting.contains("[always]")) {
            eprintln!("transparent huge pages are off here ({setting:?}): advice not checked");
            return;
        }
        let mut v: Vec<u8> = huge_vec(16 << 20);
        v.resize(16 << 20, 1);
        let at = v.as_ptr() as usize + (8 << 20);
        let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap_or_default();
        // Entries are a header line "lo-hi perms ..." (hex addresses) and "Field: value"
        // lines; keep the AnonHugePages of the entry whose range holds the array's middle.
        let mut inside = false;
        let mut huge_kb = None;
        for line in smaps.lines() {
            let first = line.split_whitespace().next().unwrap_or("");
            let range = first.split_once('-').and_then(|(lo, hi)| {
                Some((
                    usize::from_str_radix(lo, 16).ok()?,
                    usize::from_str_radix(hi, 16).ok()?,
                ))
            });
            if let Some((lo, hi)) = range {
                inside = (lo..hi).contains(&at);
            } else if let Some(kb) = line.strip_prefix("AnonHugePages:").filter(|_| inside) {
                huge_kb = kb
                    .split_whitespace()
                    .next()
                    .and_then(|k| k.parse::<u64>().ok());
            }
        }
        assert_eq!(v.iter().map(|&b| b as usize).sum::<usize>(), 16 << 20);
        // The array's interior holds at least seven whole 2 MiB pages.
        let huge_kb = huge_kb.expect("the array's mapping in /proc/self/smaps");
        assert!(
            huge_kb >= 2048,
            "a 16 MiB advised array filled is on {huge_kb} kB of 2 MiB pages"
        );
    }
}
