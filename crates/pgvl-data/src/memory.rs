//! How much memory the machine can still hand out, for refusing sizes that cannot fit before
//! allocating them.

/// The memory this machine can still hand out, in bytes (Linux's `MemAvailable`), or `None`
/// where it cannot tell.
pub fn available_memory() -> Option<u128> {
    kib_field("/proc/meminfo", "MemAvailable:")
}

/// This process's peak resident memory so far, in bytes (Linux's high-water mark, `VmHWM` of
/// `/proc/self/status`), or `None` where it cannot tell.
pub fn peak_memory() -> Option<u128> {
    kib_field("/proc/self/status", "VmHWM:")
}

/// The value in bytes of the line of `file` that starts with `key` and gives kibibytes
/// (`MemAvailable:   123 kB`).
fn kib_field(file: &str, key: &str) -> Option<u128> {
    let text = std::fs::read_to_string(file).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Reads a whole file, refusing what is not a regular file (a device such as `/dev/zero` or a
/// pipe would be read forever) and a file larger than the memory available.
pub fn read_file(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind};
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a regular file"));
    }
    if let Some(available) = available_memory()
        && u128::from(meta.len()) > available
    {
        return Err(Error::new(
            ErrorKind::OutOfMemory,
            format!(
                "{} long, more than the {} of memory available",
                show_bytes(meta.len().into()),
                show_bytes(available)
            ),
        ));
    }
    std::fs::read(path)
}

/// [`read_file`] as UTF-8 text.
pub fn read_text(path: &std::path::Path) -> std::io::Result<String> {
    String::from_utf8(read_file(path)?)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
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
