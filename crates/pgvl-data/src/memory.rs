//! How much memory the machine can still hand out, for refusing sizes that cannot fit before
//! allocating them.

/// The memory this machine can still hand out, in bytes (Linux's `MemAvailable`), or `None`
/// where it cannot tell.
pub fn available_memory() -> Option<u128> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Bytes for people (`12.3 GB`, `640 MB`).
pub fn show_bytes(b: u128) -> String {
    let b = b as f64;
    if b >= 1e12 {
        format!("{:.1} TB", b / 1e12)
    } else if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else {
        format!("{:.0} MB", b / 1e6)
    }
}
