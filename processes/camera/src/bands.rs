//! A side-by-side MJPEG frame into two rectified eyes without copying the eyes out: both are
//! rectified straight from the decoded frame ([`RectifyMap::in_frame`] maps of its two
//! column windows), in bands of output rows that the threads take one at a time.
//!
//! Why: copying the eyes out of the decoded 1280x480 frame first cost ~0.2 ms on the 2-core
//! VM and pushed the frame out of cache before rectification read it; and bands balance two
//! threads better than an eye each (one eye's map may read more rows, or its thread start
//! late). Measured (randomized order, after 30 ms idle as between frames): 0.2–0.3 ms less on
//! one thread, 0.4–1.0 ms less on two.
//!
//! Rectifying while the JPEG still decodes (zune-jpeg 0.5.16-rc3's incremental mode,
//! [`RectifyMap::src_rows`] saying which bands are ready) was measured too: each resume cost
//! more than the cache it saved on one thread, and the two threads hardly ran in parallel on
//! the VM, so it did not pay there.

use crate::decode::{DecodeError, Decoder};
use crate::rectify::RectifyMap;
use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Rectified rows per band (a unit of work).
pub const BAND_ROWS: usize = 16;

/// One band of one eye: its output rows and where they go.
struct Band<'o> {
    eye: usize,
    rows: Range<usize>,
    dst: Mutex<Option<&'o mut [u8]>>,
}

/// The bands of both eyes, from the top, the eyes alternating.
struct Bands<'o> {
    bands: Vec<Band<'o>>,
    next: AtomicUsize,
}

impl<'o> Bands<'o> {
    fn new(maps: [&RectifyMap; 2], out: [&'o mut [u8]; 2], channels: usize) -> Bands<'o> {
        let mut bands = Vec::new();
        for (eye, (map, out)) in maps.into_iter().zip(out).enumerate() {
            let row_bytes = map.out_width() as usize * channels;
            for (k, dst) in out.chunks_mut(BAND_ROWS * row_bytes.max(1)).enumerate() {
                let rows = k * BAND_ROWS..k * BAND_ROWS + dst.len() / row_bytes.max(1);
                bands.push(Band {
                    eye,
                    rows,
                    dst: Mutex::new(Some(dst)),
                });
            }
        }
        bands.sort_by_key(|b| (b.rows.start, b.eye));
        Bands {
            bands,
            next: AtomicUsize::new(0),
        }
    }

    /// Rectifies bands from `image` (the decoded frame) until none is left.
    fn run(&self, maps: [&RectifyMap; 2], image: &[u8], channels: usize) {
        while let Some(b) = self.bands.get(self.next.fetch_add(1, Ordering::Relaxed)) {
            let mut dst = b.dst.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(dst) = dst.take() {
                maps[b.eye].remap_rows(image, channels, b.rows.clone(), dst);
            }
        }
    }
}

/// Decodes the side-by-side `frame` with `decoder` and rectifies its two eyes by `maps`
/// (`in_frame` maps of the frame: the left eye's, then the right's) into `out`, on this
/// thread and `pool`'s when there is one. The same bytes as copying the eyes out and
/// rectifying them.
pub fn decode_and_rectify(
    pool: Option<&rayon::ThreadPool>,
    decoder: &mut Decoder,
    frame: &[u8],
    maps: [&RectifyMap; 2],
    channels: usize,
    out: [&mut [u8]; 2],
) -> Result<(), DecodeError> {
    let image = decoder.decode_frame(frame)?;
    let bands = Bands::new(maps, out, channels);
    match pool {
        None => bands.run(maps, image, channels),
        Some(pool) => pool.in_place_scope(|s| {
            s.spawn(|_| bands.run(maps, image, channels));
            bands.run(maps, image, channels);
        }),
    }
    Ok(())
}
