//! An image filled from the top by one thread while other threads read the rows already
//! filled: what lets rectification start on the upper rows of a frame whose JPEG is still
//! decoding further down.
//!
//! The buffer is split at the filled row count: the [`Filler`] writes only rows at or below
//! it, readers get only the rows above it, and the count is published with release/acquire,
//! so a reader sees every byte of the rows it is given.

use std::marker::PhantomData;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};

/// A borrowed image of whole rows, shared between one [`Filler`] and any number of readers.
pub struct Rows<'a> {
    ptr: NonNull<u8>,
    len: usize,
    stride: usize,
    /// Rows filled: bytes `..filled * stride` are never written again.
    filled: AtomicUsize,
    /// The filler is gone (done or failed): no more rows will come.
    closed: AtomicBool,
    filler_taken: AtomicBool,
    lock: Mutex<()>,
    more: Condvar,
    _buf: PhantomData<&'a mut [u8]>,
}

// SAFETY: the bytes are only reached through `Filler::fill` (the one writer, rows at or
// below `filled`) and `Rows::wait_for` (rows above `filled`, published with release and read
// after an acquire), so threads never touch the same byte unsynchronised; the rest is atomics
// and a mutex. The borrow is of `&mut [u8]`, which is Send.
unsafe impl Send for Rows<'_> {}
// SAFETY: as for Send: every `&self` method keeps the writer and the readers on disjoint
// rows, ordered by `filled`.
unsafe impl Sync for Rows<'_> {}

impl<'a> Rows<'a> {
    /// Shares `buf` (rows of `stride` bytes, nothing filled yet).
    ///
    /// # Panics
    /// When `stride` is 0 or does not divide `buf.len()`.
    pub fn new(buf: &'a mut [u8], stride: usize) -> Rows<'a> {
        assert!(
            stride > 0 && buf.len().is_multiple_of(stride),
            "{} bytes are not rows of {stride}",
            buf.len()
        );
        Rows {
            ptr: NonNull::from(&mut *buf).cast(),
            len: buf.len(),
            stride,
            filled: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
            filler_taken: AtomicBool::new(false),
            lock: Mutex::new(()),
            more: Condvar::new(),
            _buf: PhantomData,
        }
    }

    /// Rows in the image.
    pub fn height(&self) -> usize {
        self.len / self.stride
    }

    /// The one writer.
    ///
    /// # Panics
    /// When called a second time.
    pub fn filler(&self) -> Filler<'_, 'a> {
        assert!(
            !self.filler_taken.swap(true, Ordering::AcqRel),
            "one filler per image"
        );
        Filler { rows: self }
    }

    /// The rows filled so far (at least `n` of them), waiting until there are `n`; `None`
    /// when the filler is gone first (its frame failed to decode).
    pub fn wait_for(&self, n: usize) -> Option<&[u8]> {
        let n = n.min(self.height());
        let mut filled = self.filled.load(Ordering::Acquire);
        if filled < n {
            let mut guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
            loop {
                filled = self.filled.load(Ordering::Acquire);
                if filled >= n || self.closed.load(Ordering::Acquire) {
                    break;
                }
                guard = self.more.wait(guard).unwrap_or_else(|e| e.into_inner());
            }
        }
        (filled >= n).then(|| self.prefix(filled))
    }

    /// The rows filled so far, without waiting.
    pub fn filled(&self) -> &[u8] {
        self.prefix(self.filled.load(Ordering::Acquire))
    }

    fn prefix(&self, rows: usize) -> &[u8] {
        // SAFETY: `rows` was read from `filled` with acquire ordering, so the filler's writes
        // to those rows happened before; it never writes them again (`Filler::fill` starts
        // at `filled`), and `rows * stride <= len` (`filled` never exceeds the height).
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), rows * self.stride) }
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Release);
        let _guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.more.notify_all();
    }
}

/// Fills a [`Rows`] from the top; dropping it tells the readers that no more rows come.
pub struct Filler<'r, 'a> {
    rows: &'r Rows<'a>,
}

impl Filler<'_, '_> {
    /// Rows filled so far.
    pub fn filled(&self) -> usize {
        self.rows.filled.load(Ordering::Relaxed)
    }

    /// Writes the next `n` rows (at most the rows left) with `f`, then hands them to the
    /// readers.
    pub fn fill(&mut self, n: usize, f: impl FnOnce(&mut [u8])) {
        let r = self.rows;
        let start = self.filled();
        let n = n.min(r.height() - start);
        // SAFETY: rows `start .. start + n` are inside the buffer (n is clamped to the rows
        // left) and at or below `filled`, which no reader is given until the store below;
        // this filler is the only one (`Rows::filler`) and `&mut self` keeps it to one call
        // at a time.
        let out = unsafe {
            std::slice::from_raw_parts_mut(r.ptr.as_ptr().add(start * r.stride), n * r.stride)
        };
        f(out);
        r.filled.store(start + n, Ordering::Release);
        let _guard = r.lock.lock().unwrap_or_else(|e| e.into_inner());
        r.more.notify_all();
    }
}

impl Drop for Filler<'_, '_> {
    fn drop(&mut self) {
        self.rows.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_see_the_rows_filled_before_them() {
        let mut buf = vec![0u8; 4 * 100];
        let rows = Rows::new(&mut buf, 4);
        std::thread::scope(|s| {
            s.spawn(|| {
                let mut f = rows.filler();
                for k in 0..50u8 {
                    f.fill(2, |b| b.fill(k));
                }
            });
            for need in [1, 30, 77, 100] {
                let got = rows.wait_for(need).expect("filled");
                assert!(got.len() >= need * 4);
                for (i, row) in got.chunks_exact(4).enumerate() {
                    assert_eq!(row, [(i / 2) as u8; 4]);
                }
            }
        });
        assert_eq!(rows.filled().len(), 400);
    }

    #[test]
    fn a_gone_filler_wakes_the_readers() {
        let mut buf = vec![0u8; 40];
        let rows = Rows::new(&mut buf, 4);
        std::thread::scope(|s| {
            s.spawn(|| {
                let mut f = rows.filler();
                f.fill(3, |b| b.fill(1));
            });
            assert_eq!(rows.wait_for(10), None);
        });
        assert_eq!(rows.wait_for(3).map(<[u8]>::len), Some(12));
        // past the end: clamped to what the image has
        assert_eq!(rows.filled().len(), 12);
    }
}
