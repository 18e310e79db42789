//! Shared memory is closed to other local users: every file iceoryx2 creates for a service
//! (shared-memory segments in /dev/shm, event sockets under its root) is readable and
//! writable by its owner only. iceoryx2 creates them 0600 unless it is built with its
//! `dev_permissions` feature, which would open them to everyone; this test fails if that
//! (or anything else) ever changes it.

use iceoryx2::prelude::*;
use regrasp_tests::{shm_files, unique_prefix};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::{ServiceNames, StereoFrame};
use std::collections::BTreeSet;
use std::os::unix::fs::PermissionsExt as _;
use std::path::PathBuf;

/// iceoryx2's files outside /dev/shm (event sockets, static service descriptions).
fn root_files() -> BTreeSet<PathBuf> {
    fn walk(dir: &std::path::Path, out: &mut BTreeSet<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.insert(p);
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(std::path::Path::new("/tmp/iceoryx2"), &mut out);
    out
}

#[test]
fn a_service_s_files_are_its_owner_s_only() {
    let text = r#"
[pipeline]
prefix = "unused"
[frame]
width = 64
height = 48
[services.frames]
type = "StereoFrame"
queue = "latest"
"#;
    let cfg = PipelineConfig::parse(text, std::path::Path::new("perm.toml")).unwrap();
    let names = ServiceNames::new(&unique_prefix("perm")).unwrap();
    let (shm_before, root_before) = (shm_files(), root_files());
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let tx: Sender<StereoFrame> = Sender::open(&node, &cfg, &names, "frames").unwrap();
    let rx: Receiver<StereoFrame> = Receiver::open(&node, &cfg, &names, "frames").unwrap();
    let mut created: Vec<PathBuf> = shm_files()
        .difference(&shm_before)
        .map(|n| PathBuf::from("/dev/shm").join(n))
        .collect();
    created.extend(root_files().difference(&root_before).cloned());
    assert!(
        created.iter().any(|p| p.starts_with("/dev/shm")),
        "the service made no shared memory: {created:?}"
    );
    for p in &created {
        let mode = std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(
            mode & 0o077,
            0,
            "{} is {mode:o}: open to other local users",
            p.display()
        );
    }
    drop((tx, rx, node));
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
