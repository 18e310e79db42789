//! One machine as two hosts joined by two `regrasp-zenoh` bridges over TCP on 127.0.0.1: host A
//! (its own service prefix) runs replay and stereo and exports the frame and the cloud; host B
//! runs perception and the planner on them and exports the plans back to A. The test checks
//! contents, order and stamps (the bridge hop included) on both hosts, and that killing A's
//! bridge makes B's report its peer gone, and back when the launcher restarts it.

use iceoryx2::prelude::*;
use recording::StereoPair;
use recording::sample::{self, SampleSpec};
use regrasp_tests::launch::Launch;
use regrasp_tests::{shm_files, unique_prefix};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver};
use shared_types::topic::{Meta as _, Topic};
use shared_types::{Component, HandoverPlan, PointCloud, ServiceNames, Stamp, StereoFrame};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Both tests check /dev/shm for leftovers: one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

const W: u32 = 160;
const H: u32 = 120;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/models")
}

const SERVICES: &str = r#"
[services.stereo_frame]
type = "StereoFrame"
queue = "latest"
max_borrowed = 4
[services.point_cloud]
type = "PointCloud"
queue = "latest"
max_borrowed = 4
[services.grasp_hypothesis]
type = "GraspHypothesis"
queue = "latest"
max_elements = 16
[services.joint_state]
type = "JointState"
queue = "latest"
max_elements = 2
[services.handover_plan]
type = "HandoverPlan"
queue = "latest"
max_elements = 1
"#;

fn header() -> String {
    format!(
        "[pipeline]\nprefix = \"unused\"\nready_timeout_s = 120.0\n[frame]\nwidth = {W}\nheight = {H}\n{SERVICES}"
    )
}

fn bridge(key: &str, export: &[&str], import: &[&str], listen: u16, connect: u16) -> String {
    format!(
        r#"
[[process]]
name = "zenoh"
command = "regrasp-zenoh"
restart = "on-failure"
backoff_ms = 50
[process.settings]
key_prefix = "{key}"
export = {export:?}
import = {import:?}
listen = ["tcp/127.0.0.1:{listen}"]
connect = ["tcp/127.0.0.1:{connect}"]
"#
    )
}

fn host_a(dir: &Path, key: &str, pa: u16, pb: u16, rec: &Path) -> PathBuf {
    let text = format!(
        r#"{}
[[process]]
name = "stereo"
command = "regrasp-stereo"
inputs = {{ frame = "stereo_frame" }}
outputs = {{ cloud = "point_cloud" }}
components = ["acquisition"]
[process.settings]
num_disparities = 32
threads = 1
{}
[[process]]
name = "replay"
command = "regrasp"
args = ["replay", "{}", "--rate", "1", "--loop"]
outputs = {{ frame = "stereo_frame" }}
"#,
        header(),
        bridge(
            key,
            &["stereo_frame", "point_cloud"],
            &["handover_plan"],
            pa,
            pb
        ),
        rec.display()
    );
    let path = dir.join("host_a.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn host_b(dir: &Path, key: &str, pa: u16, pb: u16) -> PathBuf {
    let m = models();
    let text = format!(
        r#"{}
{}
[[process]]
name = "perception"
command = "regrasp-perception"
inputs = {{ frame = "stereo_frame", cloud = "point_cloud" }}
outputs = {{ hypothesis = "grasp_hypothesis" }}
components = ["denoising", "pixel_selection", "classification", "orientation", "nearest_neighbour"]
[process.settings]
grasp_point_model = "{}"
grasp_model = "{}"
[[process]]
name = "planner"
command = "regrasp-planner"
inputs = {{ hypothesis = "grasp_hypothesis", joint_state = "joint_state" }}
outputs = {{ plan = "handover_plan" }}
components = ["optimization"]
[process.settings]
max_evaluations = 400
parallel_starts = false
"#,
        header(),
        bridge(
            key,
            &["handover_plan"],
            &["stereo_frame", "point_cloud"],
            pb,
            pa
        ),
        m.join("grasp_points.json").display(),
        m.join("grasps.json").display(),
    );
    let path = dir.join("host_b.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// What the test keeps of one message.
#[derive(Debug, Clone, Copy)]
struct Seen {
    seq: u64,
    checksum: u64,
    source_index: u32,
    acquisition: Stamp,
    denoising: Stamp,
    optimization: Stamp,
    links: [Stamp; 2],
    publish_ns: u64,
}

fn bytes_of<T: Topic>(s: &runtime::Sample<T>) -> u64 {
    let p = s.payload();
    // SAFETY: the elements are plain data (`Topic::Elem: Pod`); the slice covers exactly them.
    let b =
        unsafe { std::slice::from_raw_parts(p.as_ptr().cast::<u8>(), std::mem::size_of_val(p)) };
    recording::pair::checksum(&[b])
}

/// A subscriber on one host's service.
struct Tap<T: Topic> {
    rx: Receiver<T>,
    seen: Vec<Seen>,
}

impl<T: Topic> Tap<T> {
    fn open(node: &Node<Ipc>, cfg: &PipelineConfig, prefix: &str, service: &str) -> Self {
        let names = ServiceNames::new(prefix).unwrap();
        Tap {
            rx: Receiver::open(node, cfg, &names, service).unwrap(),
            seen: Vec::new(),
        }
    }

    fn poll(&mut self, source_index: impl Fn(&T::Meta) -> u32) {
        while let Some(s) = self.rx.receive().unwrap() {
            let m = s.user_header();
            let h = m.header();
            self.seen.push(Seen {
                seq: h.seq,
                checksum: bytes_of::<T>(&s),
                source_index: source_index(m),
                acquisition: h.stamp(Component::Acquisition),
                denoising: h.stamp(Component::Denoising),
                optimization: h.stamp(Component::Optimization),
                links: h.links,
                publish_ns: h.publish_ns,
            });
        }
    }
}

struct Taps {
    frames_b: Tap<StereoFrame>,
    cloud_a: Tap<PointCloud>,
    cloud_b: Tap<PointCloud>,
    plans_a: Tap<HandoverPlan>,
}

impl Taps {
    fn poll(&mut self) {
        self.frames_b.poll(|m| m.source_index);
        self.cloud_a.poll(|_| 0);
        self.cloud_b.poll(|_| 0);
        self.plans_a.poll(|_| 0);
    }

    /// Polls until `until` holds or the timeout passes.
    fn collect(&mut self, timeout: Duration, until: impl Fn(&Taps) -> bool) {
        let end = Instant::now() + timeout;
        while Instant::now() < end && !until(self) {
            self.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn plans_after(t: &Taps, seq: u64) -> Vec<Seen> {
    t.plans_a
        .seen
        .iter()
        .filter(|p| p.seq > seq)
        .copied()
        .collect()
}

fn check_plan(p: &Seen) {
    let [out, back] = p.links;
    assert!(
        p.acquisition.is_set() && p.denoising.is_set() && p.optimization.is_set(),
        "plan {}: the stamps of both hosts: {p:?}",
        p.seq
    );
    assert!(
        out.is_set() && back.is_set(),
        "plan {}: both crossings: {p:?}",
        p.seq
    );
    // One clock (one machine): the order in time is the order along the two hosts.
    // The frame may cross while stereo still matches it: the link starts after the capture
    // and ends before perception starts.
    assert!(
        p.acquisition.start_ns <= out.start_ns,
        "capture on A, then the link: {p:?}"
    );
    assert!(
        out.start_ns <= out.end_ns && out.end_ns <= p.denoising.start_ns,
        "{p:?}"
    );
    assert!(
        p.optimization.end_ns <= back.start_ns,
        "planner on B, then the way back: {p:?}"
    );
    assert!(
        back.start_ns <= back.end_ns && back.end_ns <= p.publish_ns,
        "{p:?}"
    );
}

#[test]
fn two_hosts_joined_by_zenoh_bridges_carry_frames_clouds_and_plans() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let spec = SampleSpec {
        width: W,
        height: H,
        frames: 10,
        fps: 30.0,
    };
    let rec = dir.path().join("rec.mcap");
    sample::write(&rec, &spec, |_| {}).unwrap();
    let mut pair = StereoPair::default();
    let sums: Vec<u64> = (0..spec.frames)
        .map(|i| {
            sample::render(&spec, i, &mut pair);
            pair.checksum()
        })
        .collect();

    let key = unique_prefix("zenoh");
    let (pa, pb) = (free_port(), free_port());
    let cfg_a = host_a(dir.path(), &key, pa, pb, &rec);
    let cfg_b = host_b(dir.path(), &key, pa, pb);
    let (prefix_a, prefix_b) = (format!("{key}/a"), format!("{key}/b"));

    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let (ca, cb) = (
        PipelineConfig::load(&cfg_a).unwrap(),
        PipelineConfig::load(&cfg_b).unwrap(),
    );
    let mut taps = Taps {
        frames_b: Tap::open(&node, &cb, &prefix_b, "stereo_frame"),
        cloud_a: Tap::open(&node, &ca, &prefix_a, "point_cloud"),
        cloud_b: Tap::open(&node, &cb, &prefix_b, "point_cloud"),
        plans_a: Tap::open(&node, &ca, &prefix_a, "handover_plan"),
    };

    let mut b = Launch::start("host B", &cfg_b, &prefix_b, &[]);
    b.wait_line(0, &["process(es) ready"], Duration::from_secs(180));
    let mut a = Launch::start("host A", &cfg_a, &prefix_a, &[]);
    let bridge_a = a.pid_of("zenoh");
    a.wait_line(0, &["process(es) ready"], Duration::from_secs(180));
    let up = b.wait_line(0, &["peer bridge is up"], Duration::from_secs(60));

    taps.collect(Duration::from_secs(120), |t| t.plans_a.seen.len() >= 6);
    let plans = taps.plans_a.seen.clone();
    assert!(
        plans.len() >= 6,
        "plans came back to host A: {}",
        plans.len()
    );
    assert!(
        plans.windows(2).all(|w| w[0].seq < w[1].seq),
        "plans in order: {:?}",
        plans.iter().map(|p| p.seq).collect::<Vec<_>>()
    );
    plans.iter().for_each(check_plan);

    // Contents: every frame reaching B is the recorded pair, and B's clouds are A's, byte for
    // byte, with A's stamps (one clock: passed through unchanged) and one crossing added.
    let frames = &taps.frames_b.seen;
    assert!(!frames.is_empty());
    for f in frames {
        assert_eq!(
            f.checksum, sums[f.source_index as usize],
            "frame {} intact",
            f.seq
        );
        assert!(f.links[0].is_set() && !f.links[1].is_set(), "{f:?}");
        assert!(f.acquisition.end_ns <= f.links[0].start_ns, "{f:?}");
    }
    assert!(
        frames.windows(2).all(|w| w[0].seq < w[1].seq),
        "frames in order"
    );
    let on_a: BTreeMap<u64, Seen> = taps.cloud_a.seen.iter().map(|c| (c.seq, *c)).collect();
    let mut compared = 0;
    for c in &taps.cloud_b.seen {
        if let Some(a) = on_a.get(&c.seq) {
            assert_eq!(c.checksum, a.checksum, "cloud {} intact", c.seq);
            assert_eq!(
                c.acquisition, a.acquisition,
                "cloud {}: stamps pass through",
                c.seq
            );
            assert!(!a.links[0].is_set() && c.links[0].is_set());
            compared += 1;
        }
    }
    assert!(compared >= 3, "clouds seen on both hosts: {compared}");

    // Host A's bridge dies: B says so; the launcher restarts it; B sees it back; plans flow.
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(bridge_a),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let gone = b.wait_line(up, &["peer bridge is gone"], Duration::from_secs(60));
    a.wait_line(
        0,
        &["[ready]", "zenoh", "restart 1"],
        Duration::from_secs(60),
    );
    b.wait_line(gone, &["peer bridge is up"], Duration::from_secs(60));
    let last = taps.plans_a.seen.last().map_or(0, |p| p.seq);
    taps.collect(Duration::from_secs(120), |t| {
        plans_after(t, last + 2).len() >= 3
    });
    let resumed = plans_after(&taps, last + 2);
    assert!(
        resumed.len() >= 3,
        "plans flow again after the bridge came back: {:?}",
        resumed.iter().map(|p| p.seq).collect::<Vec<_>>()
    );
    resumed.iter().for_each(check_plan);

    // A peer that is not a bridge of this wire version is refused, by name, and B goes on.
    {
        use zenoh::Wait as _;
        let mut zc = zenoh::Config::default();
        zc.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        zc.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{pb}\"]"))
            .unwrap();
        let session = zenoh::open(zc).wait().unwrap();
        let key_frames = format!("{key}/stereo_frame");
        let mut v2 = vec![0u8; 200];
        v2[..4].copy_from_slice(b"RGZB");
        v2[4..6].copy_from_slice(&2u16.to_le_bytes());
        for (bytes, expect) in [
            (
                b"{\"not\": \"a frame\"}".to_vec(),
                "not a regrasp bridge message",
            ),
            (v2, "wire version 2"),
        ] {
            let from = b.seen.len();
            let end = Instant::now() + Duration::from_secs(30);
            // Puts reach nobody until B's subscriber is known here, and a frame from A may
            // replace one in B's one-slot queue: repeat until B says it.
            while !b.seen[from..]
                .iter()
                .any(|l| l.contains("refusing") && l.contains(expect))
            {
                assert!(Instant::now() < end, "B never refused `{expect}`");
                session.put(&key_frames, bytes.clone()).wait().unwrap();
                std::thread::sleep(Duration::from_millis(100));
                b.drain();
            }
        }
        drop(session);
    }

    a.stop_ok();
    b.stop_ok();
    drop(taps);
    drop(node);
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(
        leaked.is_empty(),
        "shared memory left behind (the killed bridge's included): {leaked:?}"
    );
}

/// A `fifo` service (arm commands) crosses in order, every message intact, in bursts larger
/// than anything a `latest` link would keep.
#[test]
fn fifo_arm_commands_cross_in_order_and_whole() {
    use shared_types::{ArmCommand, ArmCommandMeta, Header, JointWaypoint};
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shm_before = shm_files();
    let dir = tempfile::tempdir().unwrap();
    let key = unique_prefix("zfifo");
    let (pa, pb) = (free_port(), free_port());
    let services = "[services.arm_command]\ntype = \"ArmCommand\"\nqueue = \"fifo\"\ndepth = 32\nmax_elements = 64\n";
    let write = |name: &str, export: &[&str], import: &[&str], l: u16, c: u16| {
        let path = dir.path().join(name);
        let text = format!(
            "[pipeline]\nprefix = \"unused\"\nready_timeout_s = 60.0\n{services}{}",
            bridge(&key, export, import, l, c)
        );
        std::fs::write(&path, text).unwrap();
        path
    };
    let cfg_a = write("a.toml", &["arm_command"], &[], pa, pb);
    let cfg_b = write("b.toml", &[], &["arm_command"], pb, pa);
    let (prefix_a, prefix_b) = (format!("{key}/a"), format!("{key}/b"));
    let cfg = PipelineConfig::load(&cfg_a).unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let rx: Receiver<ArmCommand> = Receiver::open(
        &node,
        &cfg,
        &ServiceNames::new(&prefix_b).unwrap(),
        "arm_command",
    )
    .unwrap();
    let tx: runtime::Sender<ArmCommand> = runtime::Sender::open(
        &node,
        &cfg,
        &ServiceNames::new(&prefix_a).unwrap(),
        "arm_command",
    )
    .unwrap();
    let mut b = Launch::start("host B", &cfg_b, &prefix_b, &[]);
    b.wait_line(0, &["process(es) ready"], Duration::from_secs(120));
    let mut a = Launch::start("host A", &cfg_a, &prefix_a, &[]);
    a.wait_line(0, &["process(es) ready"], Duration::from_secs(120));

    let send = |seq: u64| {
        let n = 1 + (seq % 7) as usize;
        tx.publish(n, |m: &mut ArmCommandMeta, w: &mut [JointWaypoint]| {
            *m = ArmCommandMeta {
                header: Header::new(seq, 1),
                sequence: seq,
                count: n as u32,
                ..Default::default()
            };
            for (i, p) in w.iter_mut().enumerate() {
                *p = JointWaypoint {
                    time_s: i as f64,
                    hand_close: seq as f64,
                    ..Default::default()
                };
            }
            Ok::<_, std::convert::Infallible>(())
        })
        .unwrap()
        .unwrap();
    };
    // Probes (seq 0) until the link carries them: the bridges have found each other.
    let end = Instant::now() + Duration::from_secs(60);
    'probe: loop {
        assert!(Instant::now() < end, "nothing crossed the link");
        send(0);
        std::thread::sleep(Duration::from_millis(50));
        while let Some(s) = rx.receive().unwrap() {
            if s.user_header().header.seq == 0 {
                break 'probe;
            }
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    while rx.receive().unwrap().is_some() {}

    let total = 200u64;
    std::thread::sleep(Duration::from_millis(200));
    a.drain();
    b.drain();
    let (from_a, from_b) = (a.seen.len(), b.seen.len());
    let mut got: Vec<(u64, usize, bool)> = Vec::new();
    let take = |got: &mut Vec<(u64, usize, bool)>| {
        while let Some(s) = rx.receive().unwrap() {
            let m = s.user_header();
            let w = s.payload();
            let ok = m.count as usize == w.len()
                && w.iter()
                    .enumerate()
                    .all(|(i, p)| p.time_s == i as f64 && p.hand_close == m.sequence as f64);
            got.push((m.header.seq, w.len(), ok));
        }
    };
    // Bursts of 10 (within the local queue of 32 on either side), as the planner sends a
    // regrasp sequence.
    for burst in 0..total / 10 {
        for i in 0..10 {
            send(1 + burst * 10 + i);
        }
        std::thread::sleep(Duration::from_millis(5));
        take(&mut got);
    }
    let end = Instant::now() + Duration::from_secs(30);
    while got.len() < total as usize && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10));
        take(&mut got);
    }
    let seqs: Vec<u64> = got.iter().map(|g| g.0).collect();
    assert_eq!(
        seqs,
        (1..=total).collect::<Vec<_>>(),
        "every command, in order"
    );
    assert!(got.iter().all(|g| g.2), "every command intact");
    std::thread::sleep(Duration::from_millis(200));
    a.drain();
    b.drain();
    let warnings: Vec<&String> = a.seen[from_a..]
        .iter()
        .chain(&b.seen[from_b..])
        .filter(|l| l.contains("WARN") || l.contains("ERROR"))
        .collect();
    assert!(warnings.is_empty(), "no loss reported: {warnings:?}");

    // The receiving bridge dies: what A sends meanwhile reaches nobody, and A says so; once the
    // launcher has restarted B's bridge, commands flow again and A counts what was lost.
    let bridge_b = b.pid_of("zenoh");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(bridge_b),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    a.drain();
    let from = a.seen.len();
    let end = Instant::now() + Duration::from_secs(30);
    let mut seq = 1000;
    while !a.seen[from..]
        .iter()
        .any(|l| l.contains("no peer bridge subscribes"))
    {
        assert!(
            Instant::now() < end,
            "A never reported commands sent to nobody"
        );
        seq += 1;
        send(seq);
        std::thread::sleep(Duration::from_millis(5));
        a.drain();
    }
    b.wait_line(
        0,
        &["[ready]", "zenoh", "restart 1"],
        Duration::from_secs(60),
    );
    let end = Instant::now() + Duration::from_secs(30);
    let mut back = Vec::new();
    while back.is_empty() {
        assert!(Instant::now() < end, "no command crossed after the restart");
        seq += 1;
        send(seq);
        std::thread::sleep(Duration::from_millis(20));
        take(&mut back);
    }
    a.wait_line(
        from,
        &["subscribes to", "again", "lost meanwhile"],
        Duration::from_secs(10),
    );
    a.stop_ok();
    b.stop_ok();
    drop((rx, tx, node));
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
