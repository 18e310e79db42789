//! A loaned sample never hands a stage a previous message's bytes: after frames full of one
//! byte have gone round the publisher's whole chunk pool, a message whose `fill` writes nothing
//! of its payload arrives all zero. `publish_overwriting` skips the zeroing for a caller that
//! writes every byte.

use iceoryx2::prelude::*;
use regrasp_tests::{shm_files, unique_prefix};
use runtime::config::PipelineConfig;
use runtime::{Ipc, Receiver, Sender};
use shared_types::{Header, ServiceNames, StereoFrame};

const BYTES: usize = 64 * 48 * 3 * 2;

#[test]
fn a_payload_the_stage_does_not_write_arrives_zeroed_not_stale() {
    let text = r#"
[pipeline]
prefix = "unused"
[frame]
width = 64
height = 48
[services.frames]
type = "StereoFrame"
queue = "fifo"
"#;
    let cfg = PipelineConfig::parse(text, std::path::Path::new("loan.toml")).unwrap();
    let names = ServiceNames::new(&unique_prefix("loan")).unwrap();
    let shm_before = shm_files();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let tx: Sender<StereoFrame> = Sender::open(&node, &cfg, &names, "frames").unwrap();
    let rx: Receiver<StereoFrame> = Receiver::open(&node, &cfg, &names, "frames").unwrap();
    let send = |seq: u64, byte: Option<u8>| {
        let fill = |m: &mut shared_types::StereoFrameMeta, d: &mut [u8]| {
            m.header = Header::new(seq, 1);
            if let Some(b) = byte {
                d.fill(b);
            }
            Ok::<_, std::convert::Infallible>(())
        };
        match byte {
            // SAFETY: with a byte given, `fill` writes every byte of the payload.
            Some(_) => unsafe { tx.publish_overwriting(BYTES, fill) },
            None => tx.publish(BYTES, fill),
        }
        .unwrap()
        .unwrap();
        let s = rx.receive().unwrap().expect("the message");
        assert_eq!(s.user_header().header.seq, seq);
        s.payload().to_vec()
    };
    // well beyond any chunk pool: every chunk has held 0xAB by now
    for seq in 1..=64 {
        assert!(send(seq, Some(0xAB)).iter().all(|&b| b == 0xAB));
    }
    let untouched = send(65, None);
    assert_eq!(untouched.len(), BYTES);
    assert!(
        untouched.iter().all(|&b| b == 0),
        "{} stale bytes handed out",
        untouched.iter().filter(|&&b| b != 0).count()
    );
    assert!(send(66, Some(0x11)).iter().all(|&b| b == 0x11));
    drop((tx, rx, node));
    let leaked: Vec<_> = shm_files().difference(&shm_before).cloned().collect();
    assert!(leaked.is_empty(), "shared memory left behind: {leaked:?}");
}
