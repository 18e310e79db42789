//! `regrasp bench ipc --zenoh` without building the whole `regrasp` command: the 1.8 MB frame
//! through two `regrasp-zenoh` bridges beside raw Zenoh, in the same run.
//!
//! ```sh
//! cargo build --release -p bridge --bin regrasp-zenoh
//! cargo run --release -p ipcbench --example zenoh_hop -- [samples] [interval_us] [rounds]
//! ```

use clap::{Args as _, FromArgMatches as _};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let exe = std::env::current_exe()?;
    if args.get(1).map(String::as_str) == Some("child") {
        // The raw Zenoh subscriber process.
        let cmd = ipcbench::child::ChildArgs::augment_args(clap::Command::new("child"));
        let a = ipcbench::child::ChildArgs::from_arg_matches(&cmd.get_matches_from(&args[1..]))?;
        return ipcbench::child::main(&a);
    }
    let num = |i: usize, default: u64| -> anyhow::Result<u64> {
        Ok(match args.get(i) {
            Some(s) => s.parse()?,
            None => default,
        })
    };
    // target/release/examples/zenoh_hop -> target/release/regrasp-zenoh
    let bridge = exe
        .parent()
        .and_then(|d| d.parent())
        .map(|d| d.join("regrasp-zenoh"))
        .ok_or_else(|| anyhow::anyhow!("no target directory above {}", exe.display()))?;
    let opts = ipcbench::bridged::ZenohOptions {
        samples: num(1, 300)? as usize,
        interval: std::time::Duration::from_micros(num(2, 20_000)?),
        rounds: num(3, 5)? as usize,
        warmup: 10,
        bridge,
    };
    let cmd = ipcbench::ChildCommand {
        exe,
        leading_args: vec!["child".into()],
    };
    let report = ipcbench::bridged::run(&cmd, &opts, |m| eprintln!("{m}"))?;
    print!("{}", report.render());
    println!("target: p50 through the two bridges within 1.2x of raw Zenoh");
    Ok(())
}
