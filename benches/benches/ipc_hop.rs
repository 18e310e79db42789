//! IPC round trip through the stage runtime vs bare iceoryx2, same payloads, same run:
//! publish a 1 KB message or a 640x480 RGB stereo frame to another process, be woken by its
//! 1-byte echo. One-way percentiles (p50/p99/max) come from `regrasp bench ipc`.

use clap::Parser;
use criterion::{BenchmarkId, Criterion};
use ipcbench::pingpong::PingPong;
use ipcbench::{ChildCommand, Path};
use std::time::Duration;

const CHILD_FLAG: &str = "--ipcbench-child";

#[derive(Parser)]
struct ChildCli {
    #[command(flatten)]
    args: ipcbench::child::ChildArgs,
}

fn main() {
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some(CHILD_FLAG) {
        let cli =
            ChildCli::parse_from(std::iter::once(argv[0].clone()).chain(argv[2..].iter().cloned()));
        if let Err(e) = ipcbench::child::main(&cli.args) {
            eprintln!("ipc bench child: {e:#}");
            std::process::exit(1);
        }
        return;
    }
    let cmd = ChildCommand {
        exe: std::env::current_exe().expect("bench executable"),
        leading_args: vec![CHILD_FLAG.into()],
    };
    let mut c = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let mut group = c.benchmark_group("ipc_round_trip");
    for (label, bytes) in [("1KB", 1024usize), ("stereo_640x480", 2 * 640 * 480 * 3)] {
        for (name, path) in [("raw_iceoryx2", Path::Raw), ("runtime", Path::Runtime)] {
            let mut pp = PingPong::start(&cmd, path, bytes).expect("start the echo process");
            group.bench_with_input(BenchmarkId::new(name, label), &bytes, |b, _| {
                b.iter_custom(|iters| {
                    (0..iters)
                        .map(|_| pp.round_trip().expect("round trip"))
                        .sum()
                })
            });
        }
    }
    group.finish();
    c.final_summary();
}
