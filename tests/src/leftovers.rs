//! What a run may leave behind: processes (found by what their command line
//! names) and iceoryx2 resources (shared memory in `/dev/shm`, service and
//! node files under `/tmp/iceoryx2`, the default root of its config).

use std::collections::BTreeSet;
use std::path::Path;

const ICEORYX2_ROOT: &str = "/tmp/iceoryx2";

/// The live processes (pid, command line) whose command line contains one
/// of `needles`; this process and zombies (whose command line is empty) are
/// left out.
pub fn processes_naming(needles: &[&str]) -> Vec<(u32, String)> {
    let me = std::process::id();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut found: Vec<(u32, String)> = dir
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| pid != me)
        .filter_map(|pid| {
            let raw = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            let line = String::from_utf8_lossy(&raw).replace('\0', " ");
            let line = line.trim().to_owned();
            (!line.is_empty() && needles.iter().any(|n| line.contains(n))).then_some((pid, line))
        })
        .collect();
    found.sort();
    found
}

/// Whether process `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // "pid (comm) S ...": the state follows the last parenthesis.
    let state = stat
        .rsplit_once(')')
        .and_then(|(_, rest)| rest.split_whitespace().next());
    !matches!(state, Some("Z" | "X") | None)
}

/// The entries of `/dev/shm`, without iceoryx2's persistent `*.global_mgmt`
/// segment (there by design; `.ci/run` leaves it out too).
pub fn shm_entries() -> BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|n| !n.ends_with(".global_mgmt"))
                .collect()
        })
        .unwrap_or_default()
}

/// What run `run_id` and processes `pids` left of iceoryx2: its services'
/// files, their nodes' folders, and the entries of `/dev/shm` that were not
/// in `before`, less those that belong to other services or to the nodes
/// of other processes (other runs on this machine may come and go meanwhile).
pub fn bus_leftovers(before: &BTreeSet<String>, run_id: &str, pids: &BTreeSet<u32>) -> Vec<String> {
    let root = Path::new(ICEORYX2_ROOT);
    let mut left = Vec::new();
    // Ids in the names of shared memory that is someone else's.
    let mut foreign = Vec::new();
    let prefix = format!("durian/{run_id}/");
    for path in files(&root.join("services")) {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        match value(&text, "service_name") {
            Some(name) if name.starts_with(&prefix) => left.push(format!("service {name}")),
            _ => foreign.extend(service_id(&text)),
        }
    }
    for dir in files(&root.join("nodes"))
        .into_iter()
        .filter(|p| p.is_dir())
    {
        let details = std::fs::read_to_string(dir.join("iox2_node.details")).unwrap_or_default();
        let pid = value(&details, "process").and_then(|p| p.parse::<u32>().ok());
        if pid.is_some_and(|p| pids.contains(&p)) {
            left.push(format!(
                "node {} of process {}",
                value(&details, "name").unwrap_or("?"),
                pid.unwrap_or(0)
            ));
            continue;
        }
        for f in files(&dir) {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if let Some(port) = name
                .strip_prefix("iox2_")
                .and_then(|n| n.strip_suffix(".port_tag"))
            {
                foreign.push(port.to_owned());
            }
        }
    }
    for entry in shm_entries().difference(before) {
        if !foreign.iter().any(|id| entry.contains(&format!("_{id}"))) {
            left.push(format!("/dev/shm/{entry}"));
        }
    }
    left
}

fn files(dir: &Path) -> Vec<std::path::PathBuf> {
    std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| Some(e.ok()?.path())).collect())
        .unwrap_or_default()
}

/// The value of `key = value` (quotes removed) in iceoryx2's TOML files.
fn value<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines().find_map(|l| {
        let (k, v) = l.split_once('=')?;
        (k.trim() == key).then(|| v.trim().trim_matches('"'))
    })
}

/// A service's unique id, as its dynamic config's shared memory is named.
fn service_id(text: &str) -> Option<String> {
    let high: u128 = value(text, "unique_value")?.parse().ok()?;
    let low: u128 = value(text, "payload_value")?.parse().ok()?;
    Some(((high << 64) | low).to_string())
}
