//! A side-by-side MJPEG frame into two rectified eyes without copying the eyes out: both are
//! rectified straight from the decoded frame ([`RectifyMap::in_frame`] maps of its two
//! column windows), in bands of output rows, each band as soon as the camera rows it reads
//! ([`RectifyMap::src_rows`]) are decoded.
//!
//! Why: on the 2-core VM a 1280x480 JPEG decodes in ~1.7 ms and two cold 640x480 eyes
//! rectify in ~1.9 ms; copying the eyes out of the decoded frame first cost ~0.2 ms more and
//! pushed the frame out of cache. On one thread the JPEG is decoded in steps
//! ([`Decoder::decode_rows`]) and the bands whose rows are decoded run between steps, on rows
//! still in cache. With two threads both take bands, balanced band by band rather than an eye
//! each, once the frame is decoded: the decoder writes its image until then, so no band can
//! read it earlier. (Rectifying while the other thread decodes, from eyes copied out row by
//! row, was measured too: no faster than this on the VM, whose second core is often busy.)

use crate::decode::{DecodeError, Decoder};
use crate::rectify::RectifyMap;
use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Parts a JPEG's data is decoded in on one thread: finer overlaps more but pays a resume per
/// step (and a rare redo, see `decode::cuts`).
pub const JPEG_STEPS: usize = 4;
/// Rectified rows per band (a unit of work).
pub const BAND_ROWS: usize = 16;

/// One band of one eye: its output rows and where they go.
struct Band<'o> {
    eye: usize,
    rows: Range<usize>,
    /// Camera rows the band reads.
    need: usize,
    dst: Mutex<Option<&'o mut [u8]>>,
}

/// The bands of both eyes, taken in the order their camera rows are decoded.
struct Bands<'o> {
    bands: Vec<Band<'o>>,
    next: AtomicUsize,
}

impl<'o> Bands<'o> {
    fn new(maps: [&RectifyMap; 2], out: [&'o mut [u8]; 2], channels: usize) -> Bands<'o> {
        let mut bands = Vec::new();
        for (eye, (map, out)) in maps.into_iter().zip(out).enumerate() {
            let row_bytes = map.out_width() as usize * channels;
            for (k, dst) in out.chunks_mut(BAND_ROWS * row_bytes).enumerate() {
                let rows = k * BAND_ROWS..k * BAND_ROWS + dst.len() / row_bytes.max(1);
                bands.push(Band {
                    eye,
                    need: map.src_rows(rows.clone()),
                    rows,
                    dst: Mutex::new(Some(dst)),
                });
            }
        }
        bands.sort_by_key(|b| b.need);
        Bands {
            bands,
            next: AtomicUsize::new(0),
        }
    }

    /// Takes the next band if it reads at most `decoded` camera rows.
    fn take(&self, decoded: usize) -> Option<&Band<'o>> {
        let mut k = self.next.load(Ordering::Relaxed);
        loop {
            let b = self.bands.get(k).filter(|b| b.need <= decoded)?;
            match self
                .next
                .compare_exchange(k, k + 1, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => return Some(b),
                Err(now) => k = now,
            }
        }
    }

    /// Rectifies every band left that reads at most `decoded` rows of `image`.
    fn run(&self, maps: [&RectifyMap; 2], image: &[u8], decoded: usize, channels: usize) {
        let stride = maps[0].frame_width() as usize * channels;
        let src = &image[..decoded * stride];
        while let Some(b) = self.take(decoded) {
            let mut dst = b.dst.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(dst) = dst.take() {
                maps[b.eye].remap_rows(src, channels, b.rows.clone(), dst);
            }
        }
    }
}

/// Decodes the side-by-side `frame` with `decoder` and rectifies its two eyes by `maps`
/// (`in_frame` maps of the frame: the left eye's, then the right's) into `out`, as the module
/// says: on this thread between decode steps without a `pool`, on both threads after the
/// decode with one. The same bytes as copying the eyes out and rectifying them.
pub fn decode_and_rectify(
    pool: Option<&rayon::ThreadPool>,
    decoder: &mut Decoder,
    frame: &[u8],
    maps: [&RectifyMap; 2],
    channels: usize,
    out: [&mut [u8]; 2],
) -> Result<(), DecodeError> {
    let bands = Bands::new(maps, out, channels);
    let height = maps[0].src_height() as usize;
    match pool {
        None => {
            decoder.decode_rows(frame, JPEG_STEPS, |image, rows| {
                bands.run(maps, image, rows.end, channels)
            })?;
            bands.run(maps, decoder.image(), height, channels);
        }
        Some(pool) => {
            decoder.decode_rows(frame, 1, |_, _| {})?;
            let image = decoder.image();
            pool.in_place_scope(|s| {
                s.spawn(|_| bands.run(maps, image, height, channels));
                bands.run(maps, image, height, channels);
            });
        }
    }
    Ok(())
}
